//! Instanced scenes: meshes placed many times by affine transforms, and the
//! small text format that describes them.
//!
//! An instanced [`Scene`] holds each mesh once (its triangles, the mesh an
//! [`ObjectSpan`] of them) and a list of instances ([`Scene::instances`]),
//! each a mesh and the map from the mesh's frame into the scene's. A hit
//! names its instance and the mesh triangle's id in the scene's triangle
//! list. The world never exists as triangles: 10⁴ bunnies are 694 million.
//!
//! # The `.scene` format
//!
//! Plain text, one statement per line; `#` starts a comment.
//!
//! ```text
//! mesh bunny stanford-bunny.obj      # a name and an OBJ file (relative to
//!                                    # this file, or found in the data dir)
//! instance bunny                     # the identity
//! instance bunny scale 2 rotate 0 1 0 90 translate 1 0 0
//! instance bunny matrix 1 0 0 5  0 1 0 0  0 0 1 0   # 3×4, row-major
//! camera 0 1 5  0 0 0  45            # eye, look-at, vertical fov (degrees)
//! ```
//!
//! Transform operations apply left to right to the mesh: `scale s` or
//! `scale x y z`, `rotate ax ay az degrees` (about a unit axis through the
//! origin, right-handed), `translate x y z`, `matrix` (12 numbers). A scene
//! without `camera` gets [`super::auto_camera`] of its box. Every error
//! names the file and line.

use super::{Camera, Geometry, ObjectSpan, Scene, SceneError, auto_camera, load_obj};
use crate::bvh::instance::{Instance, check_transform};
use crate::geometry::{Triangle, bounds_of};
use crate::scene::procedural::Pcg32;
use glam::{Affine3A, Mat3, Vec3};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The scene's instances, checked: each places an existing mesh by a finite,
/// invertible transform. `meshes` is the number of meshes.
pub fn check_instances(instances: &[Instance], meshes: usize) -> Result<(), String> {
    for (i, inst) in instances.iter().enumerate() {
        if inst.object as usize >= meshes {
            return Err(format!(
                "instance {i} places mesh {} but there are {meshes} meshes",
                inst.object
            ));
        }
        if let Some(m) = inst.to_world {
            check_transform(i, &m).map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

/// A scene of `meshes` (name, triangles) placed by `instances` (mesh index
/// into `meshes`), with `camera` or, when `None`, the automatic camera.
pub fn instanced_scene(
    name: impl Into<String>,
    meshes: Vec<(String, Vec<Triangle>)>,
    instances: Vec<Instance>,
    camera: Option<Camera>,
) -> Result<Scene, SceneError> {
    let name = name.into();
    check_instances(&instances, meshes.len()).map_err(|message| SceneError::Instances {
        scene: name.clone(),
        message,
    })?;
    let mut tris = Vec::new();
    let mut objects = Vec::with_capacity(meshes.len());
    for (mesh, part) in meshes {
        let start = tris.len() as u32;
        tris.extend(part);
        objects.push(ObjectSpan::new(mesh, start..tris.len() as u32));
    }
    let mut scene = Scene {
        name,
        geometry: Geometry::Triangles(tris),
        camera: Camera::new(Vec3::ZERO, Vec3::Z, 45.0),
        objects,
        instances,
    };
    scene.camera = camera.unwrap_or_else(|| auto_camera(&scene.bounds()));
    Ok(scene)
}

/// `count` instances of a mesh with box `mesh_box` on a square field, one
/// per cell of side `spacing` (cells row by row from the origin, in X then
/// Z), each standing on Y = 0 at a jittered point of its cell, turned about
/// Y by a random angle and scaled by a random factor in [0.75, 1.25]
/// (deterministic in `seed`). The mesh's box is centred on its cell point
/// before the turn.
pub fn field(mesh_box: &crate::aabb::Aabb, count: usize, spacing: f32, seed: u64) -> Vec<Instance> {
    let side = (count as f64).sqrt().ceil().max(1.0) as usize;
    let mut rng = Pcg32::new(seed, 7);
    let base = Vec3::new(mesh_box.center().x, mesh_box.min.y, mesh_box.center().z);
    (0..count)
        .map(|i| {
            let (ix, iz) = ((i % side) as f32, (i / side) as f32);
            let jitter = 0.2 * spacing;
            let at = Vec3::new(
                (ix + 0.5) * spacing + rng.range_f32(-jitter, jitter),
                0.0,
                (iz + 0.5) * spacing + rng.range_f32(-jitter, jitter),
            );
            let turn = rng.range_f32(0.0, std::f32::consts::TAU);
            let scale = rng.range_f32(0.75, 1.25);
            let m = Affine3A::from_translation(at)
                * Affine3A::from_rotation_y(turn)
                * Affine3A::from_scale(Vec3::splat(scale))
                * Affine3A::from_translation(-base);
            Instance {
                object: 0,
                to_world: Some(m),
            }
        })
        .collect()
}

/// The camera of a [`field`] of side `width`: from above one edge, looking
/// down across the field's middle.
pub fn field_camera(width: f32) -> Camera {
    Camera::new(
        Vec3::new(0.5 * width, 0.12 * width, 1.08 * width),
        Vec3::new(0.5 * width, 0.0, 0.45 * width),
        45.0,
    )
}

/// One line of a `.scene` file, parsed.
fn parse_error(path: &Path, line: usize, message: impl Into<String>) -> SceneError {
    SceneError::Parse {
        path: path.to_path_buf(),
        line: Some(line),
        message: message.into(),
    }
}

/// Loads a `.scene` file (see the module docs). Meshes are found relative
/// to the file, then through [`super::find_mesh`].
pub fn load_scene_file(path: &Path) -> Result<Scene, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let resolve = |file: &str| -> Result<PathBuf, SceneError> {
        let beside = dir.join(file);
        if beside.is_file() {
            Ok(beside)
        } else if Path::new(file).components().count() == 1 {
            super::find_mesh(file)
        } else {
            Ok(beside)
        }
    };
    let parsed = parse_scene_text(path, &text)?;
    let mut meshes = Vec::with_capacity(parsed.meshes.len());
    for (name, file) in parsed.meshes {
        meshes.push((name, load_obj(&resolve(&file)?)?));
    }
    let name = path
        .file_stem()
        .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
    instanced_scene(name, meshes, parsed.instances, parsed.camera)
}

/// A `.scene` file's statements: meshes (name, file), instances, camera.
pub struct SceneText {
    pub meshes: Vec<(String, String)>,
    pub instances: Vec<Instance>,
    pub camera: Option<Camera>,
}

/// Parses `.scene` text; `path` names the file in errors.
pub fn parse_scene_text(path: &Path, text: &str) -> Result<SceneText, SceneError> {
    let mut out = SceneText {
        meshes: Vec::new(),
        instances: Vec::new(),
        camera: None,
    };
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let words: Vec<&str> = raw
            .split('#')
            .next()
            .unwrap_or("")
            .split_whitespace()
            .collect();
        let Some((&head, rest)) = words.split_first() else {
            continue;
        };
        let err = |m: String| parse_error(path, line, m);
        match head {
            "mesh" => {
                let [name, file] = rest else {
                    return Err(err("`mesh` takes a name and an OBJ file".into()));
                };
                if out.meshes.iter().any(|(n, _)| n == name) {
                    return Err(err(format!("mesh {name:?} is defined twice")));
                }
                out.meshes.push((name.to_string(), file.to_string()));
            }
            "instance" => {
                let Some((name, ops)) = rest.split_first() else {
                    return Err(err("`instance` takes a mesh name".into()));
                };
                let object = out
                    .meshes
                    .iter()
                    .position(|(n, _)| n == name)
                    .ok_or_else(|| {
                        err(format!(
                            "instance of mesh {name:?}, which is not defined above"
                        ))
                    })?;
                let to_world = parse_ops(ops).map_err(err)?;
                out.instances.push(Instance {
                    object: object as u32,
                    to_world,
                });
            }
            "camera" => {
                let v = numbers(rest, 7, "camera").map_err(err)?;
                if !(v[6] > 0.0 && v[6] < 180.0) {
                    return Err(err(format!(
                        "camera field of view {} is not in (0, 180) degrees",
                        v[6]
                    )));
                }
                let (eye, at) = (Vec3::new(v[0], v[1], v[2]), Vec3::new(v[3], v[4], v[5]));
                if eye == at {
                    return Err(err("camera eye and look-at point are the same".into()));
                }
                out.camera = Some(Camera::new(eye, at, v[6]));
            }
            other => {
                return Err(err(format!(
                    "unknown statement {other:?} (expected mesh, instance or camera)"
                )));
            }
        }
    }
    if out.meshes.is_empty() {
        return Err(SceneError::Parse {
            path: path.to_path_buf(),
            line: None,
            message: "no `mesh` statement".into(),
        });
    }
    Ok(out)
}

/// `n` finite numbers from `words`, exactly.
fn numbers(words: &[&str], n: usize, what: &str) -> Result<Vec<f32>, String> {
    if words.len() != n {
        return Err(format!("`{what}` takes {n} numbers, got {}", words.len()));
    }
    words
        .iter()
        .map(|w| match w.parse::<f32>() {
            Ok(x) if x.is_finite() => Ok(x),
            _ => Err(format!("`{what}`: {w:?} is not a finite number")),
        })
        .collect()
}

/// An instance's transform operations, composed left to right; `None` for
/// none at all (the identity, traced bit for bit as the mesh).
fn parse_ops(ops: &[&str]) -> Result<Option<Affine3A>, String> {
    let mut m: Option<Affine3A> = None;
    let mut rest = ops;
    while let Some((&op, after)) = rest.split_first() {
        let arity = |n: usize| -> Result<Vec<f32>, String> {
            if after.len() < n {
                return Err(format!("`{op}` takes {n} numbers, got {}", after.len()));
            }
            numbers(&after[..n], n, op)
        };
        let (step, used) = match op {
            "translate" => {
                let v = arity(3)?;
                (Affine3A::from_translation(Vec3::new(v[0], v[1], v[2])), 3)
            }
            "scale" => {
                let leading = after
                    .iter()
                    .take(3)
                    .take_while(|w| w.parse::<f32>().is_ok())
                    .count();
                if leading == 3 {
                    let v = arity(3)?;
                    (Affine3A::from_scale(Vec3::new(v[0], v[1], v[2])), 3)
                } else {
                    let v = arity(1)?;
                    (Affine3A::from_scale(Vec3::splat(v[0])), 1)
                }
            }
            "rotate" => {
                let v = arity(4)?;
                let axis = Vec3::new(v[0], v[1], v[2]);
                if axis.length_squared() == 0.0 {
                    return Err("`rotate` axis is zero".into());
                }
                (
                    Affine3A::from_axis_angle(axis.normalize(), v[3].to_radians()),
                    4,
                )
            }
            "matrix" => {
                let v = arity(12)?;
                let rows = |r: usize| Vec3::new(v[4 * r], v[4 * r + 1], v[4 * r + 2]);
                let linear = Mat3::from_cols(rows(0), rows(1), rows(2)).transpose();
                (
                    Affine3A::from_mat3_translation(linear, Vec3::new(v[3], v[7], v[11])),
                    12,
                )
            }
            other => {
                return Err(format!(
                    "unknown transform {other:?} (expected translate, scale, rotate or matrix)"
                ));
            }
        };
        m = Some(m.map_or(step, |m| step * m));
        rest = &after[used..];
    }
    Ok(m)
}

/// The `.scene` text of an instanced scene whose meshes are written to
/// `files` (one OBJ per mesh, in the scene's mesh order). Transforms are
/// written as `matrix` with every digit an f32 needs, so a scene read back
/// places its meshes bit for bit.
pub fn scene_text(scene: &Scene, files: &[String]) -> String {
    let mut s = format!("# {}: {} instances\n", scene.name, scene.instances.len());
    let spans = scene.object_spans();
    for (span, file) in spans.iter().zip(files) {
        let _ = writeln!(s, "mesh {} {file}", mesh_word(&span.name));
    }
    let c = &scene.camera;
    let _ = writeln!(
        s,
        "camera {} {} {}  {} {} {}  {}",
        c.eye.x, c.eye.y, c.eye.z, c.look_at.x, c.look_at.y, c.look_at.z, c.vfov_deg
    );
    for inst in &scene.instances {
        let name = mesh_word(&spans[inst.object as usize].name);
        match inst.to_world {
            None => {
                let _ = writeln!(s, "instance {name}");
            }
            Some(m) => {
                let r = m.matrix3.transpose().to_cols_array();
                let t = m.translation;
                let _ = writeln!(
                    s,
                    "instance {name} matrix {} {} {} {}  {} {} {} {}  {} {} {} {}",
                    r[0], r[1], r[2], t.x, r[3], r[4], r[5], t.y, r[6], r[7], r[8], t.z
                );
            }
        }
    }
    s
}

/// A mesh name as one word of the format.
pub fn mesh_word(name: &str) -> String {
    let w: String = name
        .chars()
        .map(|c| {
            if c.is_whitespace() || c == '#' {
                '_'
            } else {
                c
            }
        })
        .collect();
    if w.is_empty() { "mesh".into() } else { w }
}

/// The triangles of `mesh` of `scene` (its span).
pub fn mesh_triangles<'a>(scene: &'a Scene, span: &ObjectSpan) -> &'a [Triangle] {
    let tris = scene.triangles().unwrap_or(&[]);
    &tris[span.ids.start as usize..span.ids.end as usize]
}

/// The box of the meshes' triangles in the scene's frame under each
/// instance: the union of the instances' boxes.
pub fn instanced_bounds(scene: &Scene) -> crate::aabb::Aabb {
    let spans = scene.object_spans();
    let boxes: Vec<crate::aabb::Aabb> = spans
        .iter()
        .map(|s| bounds_of(mesh_triangles(scene, s)))
        .collect();
    scene
        .instances
        .iter()
        .fold(crate::aabb::Aabb::EMPTY, |b, inst| {
            let local = boxes[inst.object as usize];
            let world = match inst.to_world {
                None => local,
                Some(m) => crate::bvh::instance::world_box(&m, &local),
            };
            b.union(&world)
        })
}

/// Hits of an instanced scene with the ids of its world as one list of
/// triangles, for a `.hits` file (which has no instance field): instance
/// by instance, each its mesh's triangles in order, so the id is the
/// triangles of every earlier instance plus the triangle's place in its
/// mesh. An error when the world has more ids than 32 bits hold.
pub fn world_ids(
    scene: &Scene,
    hits: &[Option<crate::ray::Hit>],
) -> Result<Vec<Option<crate::ray::Hit>>, String> {
    let spans = scene.object_spans();
    let mut first = Vec::with_capacity(scene.instances.len());
    let mut total = 0u64;
    for inst in &scene.instances {
        first.push(total);
        total += spans[inst.object as usize].ids.len() as u64;
    }
    if total >= u64::from(crate::ray::NO_HIT) {
        return Err(format!(
            "scene {}: {total} triangles placed; a .hits file's 32-bit triangle ids cannot name them",
            scene.name
        ));
    }
    Ok(hits
        .iter()
        .map(|h| {
            h.map(|h| {
                let inst = &scene.instances[h.instance as usize];
                let local = h.prim - spans[inst.object as usize].ids.start;
                crate::ray::Hit {
                    prim: (first[h.instance as usize] + u64::from(local)) as u32,
                    instance: crate::ray::NO_INSTANCE,
                    ..h
                }
            })
        })
        .collect())
}
