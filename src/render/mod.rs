//! Images of a scene: shaded by normals or ambient occlusion ([`shade`]),
//! and cost images ([`cost`]), coloured by the traversal work of each
//! pixel's ray.

pub mod cost;
pub mod shade;
