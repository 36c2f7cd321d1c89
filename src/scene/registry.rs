//! The built-in scenes, where their meshes are found, and loading by name.

use super::procedural::{
    FLAKE_LEVEL, FLAKE_SUBDIV, SOUP_SEED, SOUP_TRIANGLES, STADIUM_RATIO, glass_table_parts,
    sphere_flake, stadium_parts, tessellate_spheres, triangle_soup,
};
use super::{Camera, Geometry, ObjectSpan, Scene, SceneError, load_obj_objects};
use crate::aabb::Aabb;
use glam::Vec3;
use std::path::{Path, PathBuf};

/// The scene [`load_scene`] callers should use when none is named.
pub const DEFAULT_SCENE: &str = "flake";

/// A built-in scene as listed by [`scenes`].
#[derive(Clone, Debug, PartialEq)]
pub struct SceneInfo {
    pub name: &'static str,
    pub description: &'static str,
    /// The mesh file name (looked up with [`find_mesh`]), or `"procedural"`.
    pub source: &'static str,
    pub camera: Camera,
    pub procedural: bool,
}

fn mesh(
    name: &'static str,
    file: &'static str,
    description: &'static str,
    eye: [f32; 3],
    look_at: [f32; 3],
    vfov: f32,
) -> SceneInfo {
    SceneInfo {
        name,
        description,
        source: file,
        camera: look(eye, look_at, vfov),
        procedural: false,
    }
}

fn procedural(name: &'static str, description: &'static str, camera: Camera) -> SceneInfo {
    SceneInfo {
        name,
        description,
        source: "procedural",
        camera,
        procedural: true,
    }
}

/// A field of instances of one mesh ([`super::instanced::field`]).
#[derive(Clone, Copy, Debug)]
struct Field {
    count: usize,
    spacing: f32,
    seed: u64,
}

impl Field {
    fn width(&self) -> f32 {
        (self.count as f64).sqrt().ceil() as f32 * self.spacing
    }
}

/// The bunny (about 0.16 across) in cells of 0.25.
const BUNNY_FIELD: Field = Field {
    count: 10_000,
    spacing: 0.25,
    seed: 0xb0b,
};

/// The knot (about 0.6 across) in cells of 1.
const KNOT_FIELD: Field = Field {
    count: 10_000,
    spacing: 1.0,
    seed: 0xc0c,
};

fn instanced(
    name: &'static str,
    source: &'static str,
    description: &'static str,
    field: Field,
) -> SceneInfo {
    SceneInfo {
        name,
        description,
        source,
        camera: super::instanced::field_camera(field.width()),
        procedural: source == "procedural",
    }
}

/// The field of a built-in instanced scene.
fn field_of(name: &str) -> Option<Field> {
    match name {
        "bunnies-1e4" => Some(BUNNY_FIELD),
        "knots-1e4" => Some(KNOT_FIELD),
        _ => None,
    }
}

fn look(eye: [f32; 3], look_at: [f32; 3], vfov: f32) -> Camera {
    Camera::new(Vec3::from(eye), Vec3::from(look_at), vfov)
}

/// Every built-in scene: the protocol's mesh scenes with exactly the cameras
/// of PROTOCOL.md, then the procedural ones.
pub fn scenes() -> Vec<SceneInfo> {
    vec![
        mesh(
            "bunny",
            "stanford-bunny.obj",
            "Stanford bunny (Stanford 3D Scanning Repository), 69,451 triangles",
            [-0.02, 0.12, 0.26],
            [-0.017, 0.11, 0.0],
            45.0,
        ),
        mesh(
            "kitchen",
            "kitchen.obj",
            "kitchen interior (Blender export), 56,939 triangles in 278 objects",
            [3.0, 1.5, 1.4],
            [-3.9438584, 1.5, -1.7303504],
            90.0,
        ),
        mesh(
            "cornell",
            "cornell_box.obj",
            "Cornell box, 3,968 triangles",
            [0.0, 1.0, 2.1],
            [0.0, 1.0, 0.0],
            90.0,
        ),
        mesh(
            "teapot",
            "teapot.obj",
            "Utah teapot, 6,320 triangles",
            [0.0, 3.4, 6.4],
            [0.2, 1.45, 0.0],
            45.0,
        ),
        mesh(
            "ogre",
            "ogre.obj",
            "ogre character (Kiaran Ritchie), 124,008 triangles",
            [0.0, 17.0, 33.0],
            [0.0, 16.0, 0.0],
            60.0,
        ),
        procedural(
            "flake",
            "SPD sphere flake, level 3: 820 spheres as 80-triangle icospheres, 65,600 triangles",
            look([2.1, 1.9, 3.9], [0.0, 0.35, 0.0], 45.0),
        ),
        procedural(
            "flake-spheres",
            "SPD sphere flake, level 3: 820 analytic spheres",
            look([2.1, 1.9, 3.9], [0.0, 0.35, 0.0], 45.0),
        ),
        procedural(
            "stadium",
            "teapot in a stadium: an 81,920-triangle trefoil knot of size 1 in a 4,658-triangle stadium 2500 times larger",
            look([0.0, 0.05, 0.62], [0.0, 0.0, 0.0], 45.0),
        ),
        procedural(
            "stadium-1e2",
            "teapot in a stadium at ratio 100: the stadium scene's knot in a stadium 100 times larger",
            look([0.0, 0.05, 0.62], [0.0, 0.0, 0.0], 45.0),
        ),
        procedural(
            "stadium-1e3",
            "teapot in a stadium at ratio 1000",
            look([0.0, 0.05, 0.62], [0.0, 0.0, 0.0], 45.0),
        ),
        procedural(
            "stadium-1e4",
            "teapot in a stadium at ratio 10000",
            look([0.0, 0.05, 0.62], [0.0, 0.0, 0.0], 45.0),
        ),
        procedural(
            "glass-table",
            "a closed glass slab on legs in a cluttered room, nothing touching the glass: 62,636 triangles in 8 objects, the slab a dielectric",
            look([0.0, 1.9, 1.9], [0.0, 0.7, 0.0], 50.0),
        ),
        instanced(
            "bunnies-1e4",
            "stanford-bunny.obj",
            "10,000 instances of the Stanford bunny on a 100 × 100 field, turned and scaled at random: 694 million triangles from one mesh",
            BUNNY_FIELD,
        ),
        instanced(
            "knots-1e4",
            "procedural",
            "10,000 instances of the stadium's 81,920-triangle knot on a 100 × 100 field, turned and scaled at random: 819 million triangles from one mesh",
            KNOT_FIELD,
        ),
        procedural(
            "soup",
            "100,000 small random triangles in the unit cube (seed 0x5eed)",
            look([1.05, 1.25, 2.3], [0.5, 0.5, 0.5], 45.0),
        ),
    ]
}

/// The camera used for an OBJ file that is not a built-in scene: it looks at
/// the centre `c` of `bounds` from `c + (0.3, 0.4, 1.0) · 1.2 · L` (L the
/// diagonal's length, 1 if the box is a point) with a 45° vertical field of
/// view. That eye is 1.34 L from the centre, so the bounding sphere (radius
/// L / 2) fits in the 45° view.
pub fn auto_camera(bounds: &Aabb) -> Camera {
    let c = bounds.center();
    let l = bounds.diagonal();
    let l = if l > 0.0 && l.is_finite() { l } else { 1.0 };
    Camera::new(c + Vec3::new(0.3, 0.4, 1.0) * (1.2 * l), c, 45.0)
}

/// The data directory for meshes: `$VOLLEY_DATA` if set (whether or not it
/// exists, so that a wrong setting shows up in the error), else
/// `../shared/data` relative to the current directory if it exists, else the
/// crate's own `data/` if it exists.
pub fn data_dir() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("VOLLEY_DATA") {
        return Some(PathBuf::from(dir));
    }
    mesh_search_dirs().into_iter().find(|d| d.is_dir())
}

/// The directories [`find_mesh`] searches, in order: only `$VOLLEY_DATA`
/// when it is set, else `../shared/data` and `data/` (relative to the
/// current directory).
pub fn mesh_search_dirs() -> Vec<PathBuf> {
    match std::env::var_os("VOLLEY_DATA") {
        Some(dir) => vec![PathBuf::from(dir)],
        None => vec![
            Path::new("..").join("shared").join("data"),
            PathBuf::from("data"),
        ],
    }
}

/// The path of mesh `file` (e.g. `"stanford-bunny.obj"`): the first of
/// [`mesh_search_dirs`] that holds it. The error lists where it looked.
pub fn find_mesh(file: &str) -> Result<PathBuf, SceneError> {
    let searched = mesh_search_dirs();
    searched
        .iter()
        .map(|d| d.join(file))
        .find(|p| p.is_file())
        .ok_or_else(|| SceneError::MeshNotFound {
            file: file.to_string(),
            searched,
        })
}

/// Loads a built-in scene by name (see [`scenes`]), or else a `.scene`
/// file of instances ([`super::instanced`]), or else an OBJ file:
/// `name_or_path` is taken as a path if it exists, ends in `.obj` or holds a
/// path separator. A bare file name that does not exist is also looked up
/// with [`find_mesh`] (so `"beast.obj"` finds the data directory's copy). A
/// file gets the [`auto_camera`] and its file stem as the scene name.
pub fn load_scene(name_or_path: &str) -> Result<Scene, SceneError> {
    if let Some(info) = scenes().into_iter().find(|s| s.name == name_or_path) {
        return load_builtin(&info);
    }
    let path = Path::new(name_or_path);
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("scene"))
    {
        return super::instanced::load_scene_file(path);
    }
    let looks_like_path = path.exists()
        || name_or_path.contains(['/', '\\'])
        || path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    if !looks_like_path {
        return Err(SceneError::UnknownScene {
            name: name_or_path.to_string(),
            valid: scenes().iter().map(|s| s.name.to_string()).collect(),
        });
    }
    let file = if !path.exists() && path.components().count() == 1 {
        find_mesh(name_or_path)?
    } else {
        path.to_path_buf()
    };
    let (tris, objects) = load_obj_objects(&file)?;
    let name = file.file_stem().map_or_else(
        || name_or_path.to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    let mut scene = Scene {
        name,
        geometry: Geometry::Triangles(tris),
        camera: Camera::new(Vec3::ZERO, Vec3::Z, 45.0),
        objects,
        instances: Vec::new(),
    };
    scene.camera = auto_camera(&scene.bounds());
    Ok(scene)
}

fn load_builtin(info: &SceneInfo) -> Result<Scene, SceneError> {
    if let Some(field) = field_of(info.name) {
        let (mesh, tris) = if info.procedural {
            ("knot", stadium_parts(STADIUM_RATIO).0)
        } else {
            ("bunny", super::load_obj(&find_mesh(info.source)?)?)
        };
        let instances = super::instanced::field(
            &crate::geometry::bounds_of(&tris),
            field.count,
            field.spacing,
            field.seed,
        );
        return super::instanced::instanced_scene(
            info.name,
            vec![(mesh.to_string(), tris)],
            instances,
            Some(info.camera),
        );
    }
    let mut objects = Vec::new();
    let geometry = if info.procedural {
        let stadium_at = |ratio: f32, objects: &mut Vec<ObjectSpan>| {
            let (mut tris, stands) = stadium_parts(ratio);
            let object = tris.len() as u32;
            tris.extend(stands);
            objects.push(ObjectSpan::new("knot", 0..object));
            objects.push(ObjectSpan::new("stadium", object..tris.len() as u32));
            Geometry::Triangles(tris)
        };
        match info.name {
            "flake" => {
                Geometry::Triangles(tessellate_spheres(&sphere_flake(FLAKE_LEVEL), FLAKE_SUBDIV))
            }
            "flake-spheres" => Geometry::Spheres(sphere_flake(FLAKE_LEVEL)),
            "stadium" => stadium_at(STADIUM_RATIO, &mut objects),
            "stadium-1e2" => stadium_at(1e2, &mut objects),
            "stadium-1e3" => stadium_at(1e3, &mut objects),
            "stadium-1e4" => stadium_at(1e4, &mut objects),
            "soup" => Geometry::Triangles(triangle_soup(SOUP_TRIANGLES, SOUP_SEED)),
            "glass-table" => {
                let mut tris = Vec::new();
                for (name, dielectric, part) in glass_table_parts() {
                    let start = tris.len() as u32;
                    tris.extend(part);
                    objects.push(ObjectSpan {
                        dielectric,
                        ..ObjectSpan::new(name, start..tris.len() as u32)
                    });
                }
                Geometry::Triangles(tris)
            }
            other => unreachable!("procedural scene {other} has no generator"),
        }
    } else {
        let (tris, spans) = load_obj_objects(&find_mesh(info.source)?)?;
        objects = spans;
        Geometry::Triangles(tris)
    };
    Ok(Scene {
        name: info.name.to_string(),
        geometry,
        camera: info.camera,
        objects,
        instances: Vec::new(),
    })
}
