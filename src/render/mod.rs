//! Images of a scene beyond the hits: cost images ([`cost`]), coloured by
//! the traversal work of each pixel's ray.

pub mod cost;
