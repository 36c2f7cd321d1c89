//! Scenes: OBJ meshes, the protocol's named scenes, procedural scenes.
//!
//! - [`load_obj`] / [`load_obj_bytes`] read Wavefront OBJ through tobj with
//!   the protocol's rules (fan triangulation in file order, triangle ids in
//!   file order over all models) and reject bad files with a [`SceneError`]
//!   instead of panicking; [`write_obj`] writes triangles back bit-exactly.
//! - [`scenes`] lists the built-in scenes and [`load_scene`] loads one by name
//!   (or any `.obj` path), meshes being found through [`find_mesh`].
//! - The procedural generators ([`sphere_flake`], [`icosphere`],
//!   [`stadium`], [`triangle_soup`], ...) need no files and are deterministic.

mod camera;
pub mod instanced;
mod obj;
mod procedural;
mod registry;

pub use camera::{Camera, CameraBasis};
pub use obj::{
    DIELECTRIC_MATERIAL, OPAQUE_MATERIAL, load_obj, load_obj_bytes, load_obj_objects,
    write_materials, write_obj, write_obj_objects,
};
pub use procedural::{
    FLAKE_LEVEL, FLAKE_SUBDIV, GLASS_TOP, Pcg32, SOUP_SEED, SOUP_TRIANGLES, STADIUM_RATIO,
    glass_table_parts, icosphere, sphere_flake, stadium, stadium_parts, tessellate_spheres,
    torus_knot, triangle_soup, unit_icosphere,
};
pub use registry::{
    DEFAULT_SCENE, SceneInfo, auto_camera, data_dir, find_mesh, load_scene, mesh_search_dirs,
    scenes,
};

use crate::aabb::Aabb;
use crate::accel::spec::PrimKind;
use crate::geometry::{GeometryError, Primitive, Sphere, Triangle, bounds_of};
use std::path::PathBuf;

/// Why a scene or mesh could not be loaded. Every message is one line that
/// names the file (or scene) and the reason.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// The file is missing or cannot be read.
    #[error("{}: cannot read: {message}", path.display())]
    Io { path: PathBuf, message: String },
    /// The file is not OBJ text tobj accepts. `line` is 1-based, when known.
    #[error("{}: {}{message}", path.display(), at_line(*line))]
    Parse {
        path: PathBuf,
        line: Option<usize>,
        message: String,
    },
    /// The file parsed but holds no triangles (no faces, or only points and
    /// lines).
    #[error("{}: no triangles (the file has no faces with three or more vertices)", path.display())]
    Empty { path: PathBuf },
    /// A face refers to a vertex that does not exist. `index` is the index as
    /// written in the file (1-based, negative for relative indices) and
    /// `vertex_count` the number of vertices it could refer to.
    #[error(
        "{}: {}face in model {model:?} uses vertex index {index}, but there are only {vertex_count} vertices",
        path.display(), at_line(*line)
    )]
    IndexOutOfRange {
        path: PathBuf,
        model: String,
        line: Option<usize>,
        index: i64,
        vertex_count: usize,
    },
    /// A vertex of triangle `triangle` (its id: position in file order) has a
    /// NaN or infinite coordinate.
    #[error("{}: triangle {triangle} (model {model:?}) has a NaN or infinite vertex {position}", path.display())]
    NonFinite {
        path: PathBuf,
        triangle: usize,
        model: String,
        position: glam::Vec3,
    },
    /// A built-in scene's mesh file was not found in any data directory.
    #[error(
        "mesh {file:?} not found; looked in: {} (set VOLLEY_DATA to the directory holding the meshes; when set, it is the only place searched)",
        list_dirs(searched)
    )]
    MeshNotFound {
        file: String,
        searched: Vec<PathBuf>,
    },
    /// Neither a built-in scene name nor an OBJ file path.
    #[error("unknown scene {name:?}; valid scenes: {} (or a path to an .obj file)", valid.join(", "))]
    UnknownScene { name: String, valid: Vec<String> },
    /// An instanced scene's instances are not valid: a mesh index out of
    /// range, or a transform that is not finite or not invertible.
    #[error("scene {scene}: {message}")]
    Instances { scene: String, message: String },
    /// The geometry failed [`Primitive::validate`].
    #[error(transparent)]
    Geometry(#[from] GeometryError),
}

fn at_line(line: Option<usize>) -> String {
    line.map(|l| format!("line {l}: ")).unwrap_or_default()
}

fn list_dirs(dirs: &[PathBuf]) -> String {
    if dirs.is_empty() {
        return "(no directory)".to_string();
    }
    dirs.iter()
        .map(|d| d.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// A scene's primitives: one kind per scene, so accelerators stay monomorphic.
#[derive(Clone, Debug, PartialEq)]
pub enum Geometry {
    Triangles(Vec<Triangle>),
    Spheres(Vec<Sphere>),
}

/// One object of a scene: a name and the range of primitive ids it holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObjectSpan {
    /// The OBJ object or group name, or the procedural part's name.
    pub name: String,
    pub ids: std::ops::Range<u32>,
    /// Marked as a dielectric (glass): rays that start inside it may be
    /// traced against it alone, where that is proven to give the same hit
    /// ([`crate::objects::dielectric`]).
    pub dielectric: bool,
}

impl ObjectSpan {
    /// An object that is not a dielectric.
    pub fn new(name: impl Into<String>, ids: std::ops::Range<u32>) -> ObjectSpan {
        ObjectSpan {
            name: name.into(),
            ids,
            dielectric: false,
        }
    }
}

/// A loaded scene: its primitives, its objects and the camera the benchmark
/// uses for it.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The built-in name, or the file stem of a loaded `.obj` path.
    pub name: String,
    pub geometry: Geometry,
    pub camera: Camera,
    /// The scene's objects, ranges of primitive ids in order that tile
    /// `0..primitive_count()`; empty means one object, the whole scene
    /// ([`Scene::object_spans`] gives them either way).
    pub objects: Vec<ObjectSpan>,
    /// The instances of an instanced scene ([`instanced`]): each places one
    /// of the objects (its index in [`Scene::object_spans`]) by a transform
    /// into the scene's frame. Empty: every object once, where it lies.
    pub instances: Vec<crate::bvh::instance::Instance>,
}

impl Scene {
    /// A scene of one object.
    pub fn new(name: impl Into<String>, geometry: Geometry, camera: Camera) -> Scene {
        Scene {
            name: name.into(),
            geometry,
            camera,
            objects: Vec::new(),
            instances: Vec::new(),
        }
    }

    /// Whether the scene places its objects by instances.
    pub fn is_instanced(&self) -> bool {
        !self.instances.is_empty()
    }

    /// The triangles the scene's world holds: each instance's mesh counted
    /// once per instance (the primitive count for other scenes).
    pub fn world_primitive_count(&self) -> u64 {
        if !self.is_instanced() {
            return self.primitive_count() as u64;
        }
        let spans = self.object_spans();
        self.instances
            .iter()
            .map(|i| spans[i.object as usize].ids.len() as u64)
            .sum()
    }

    /// Triangle `prim` as instance `instance` places it in the scene's frame
    /// (vertices transformed in f64, then rounded); the triangle itself for
    /// [`crate::ray::NO_INSTANCE`] or a scene that is not instanced.
    pub fn world_triangle(&self, instance: u32, prim: u32) -> Option<Triangle> {
        let tri = *self.triangles()?.get(prim as usize)?;
        if instance == crate::ray::NO_INSTANCE || !self.is_instanced() {
            return Some(tri);
        }
        let Some(m) = self.instances.get(instance as usize)?.to_world else {
            return Some(tri);
        };
        let m = crate::bvh::instance::exact(&m);
        let place = |v: glam::Vec3| m.transform_point3(v.as_dvec3()).as_vec3();
        Some(Triangle::new(place(tri.v0), place(tri.v1), place(tri.v2)))
    }

    /// The objects, at least one (the whole scene when none are given).
    pub fn object_spans(&self) -> Vec<ObjectSpan> {
        if self.objects.is_empty() {
            vec![ObjectSpan::new(
                self.name.clone(),
                0..self.primitive_count() as u32,
            )]
        } else {
            self.objects.clone()
        }
    }

    /// The box around every primitive (in an instanced scene, around every
    /// instance's box in the scene's frame).
    pub fn bounds(&self) -> Aabb {
        if self.is_instanced() {
            return instanced::instanced_bounds(self);
        }
        match &self.geometry {
            Geometry::Triangles(t) => bounds_of(t),
            Geometry::Spheres(s) => bounds_of(s),
        }
    }

    /// The triangles, if this is a triangle scene.
    pub fn triangles(&self) -> Option<&[Triangle]> {
        match &self.geometry {
            Geometry::Triangles(t) => Some(t),
            Geometry::Spheres(_) => None,
        }
    }

    /// The spheres, if this is a sphere scene.
    pub fn spheres(&self) -> Option<&[Sphere]> {
        match &self.geometry {
            Geometry::Spheres(s) => Some(s),
            Geometry::Triangles(_) => None,
        }
    }

    /// Number of primitives (triangles or spheres).
    pub fn primitive_count(&self) -> usize {
        match &self.geometry {
            Geometry::Triangles(t) => t.len(),
            Geometry::Spheres(s) => s.len(),
        }
    }

    /// The primitive kind.
    pub fn kind(&self) -> PrimKind {
        match &self.geometry {
            Geometry::Triangles(_) => Triangle::PRIM,
            Geometry::Spheres(_) => Sphere::PRIM,
        }
    }

    /// Checks every primitive with [`Primitive::validate`].
    pub fn validate(&self) -> Result<(), SceneError> {
        match &self.geometry {
            Geometry::Triangles(t) => crate::geometry::validate_all(t)?,
            Geometry::Spheres(s) => crate::geometry::validate_all(s)?,
        }
        if self.is_instanced() {
            instanced::check_instances(&self.instances, self.object_spans().len()).map_err(
                |message| SceneError::Instances {
                    scene: self.name.clone(),
                    message,
                },
            )?;
        }
        Ok(())
    }

    /// The scene as triangles: the triangles themselves, or each sphere as an
    /// icosphere of [`FLAKE_SUBDIV`] subdivisions (the tessellation of the
    /// `flake` scene). This is what an OBJ export of the scene contains.
    pub fn to_triangles(&self) -> Vec<Triangle> {
        match &self.geometry {
            Geometry::Triangles(t) => t.clone(),
            Geometry::Spheres(s) => tessellate_spheres(s, FLAKE_SUBDIV),
        }
    }
}
