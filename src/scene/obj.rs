//! Wavefront OBJ reading (through tobj) and writing.
//!
//! Reading follows PROTOCOL.md: faces with more than three vertices are
//! fan-triangulated in file order (`(0,1,2), (0,2,3), ...`, tobj's
//! `triangulate`), and triangle ids are the order of triangles after
//! concatenating all models in file order. Points and lines (faces of one or
//! two vertices) are skipped: they have no area and no protocol mesh has any.
//! Material libraries are never opened, so a missing `.mtl` is no error; this
//! does not change the triangles or their order (a material change only
//! splits models, which are concatenated again).
//!
//! tobj reports *what* went wrong but not *where*. On an error this module
//! scans the text once more, following tobj's rules, to name the line and,
//! for a bad face index, the index and the vertex count.

use super::{ObjectSpan, SceneError};
use crate::geometry::Triangle;
use glam::Vec3;
use std::collections::HashMap;
use std::io::{self, Write};
use std::path::Path;

/// Loads every triangle of an OBJ file, in protocol order.
///
/// Errors: [`SceneError::Io`] if the file cannot be read, [`SceneError::Parse`]
/// if tobj rejects it (with the line when it can be found),
/// [`SceneError::IndexOutOfRange`] for a face index past the vertices,
/// [`SceneError::NonFinite`] for a NaN or infinite vertex of a triangle and
/// [`SceneError::Empty`] when there are no triangles. Never panics.
pub fn load_obj(path: &Path) -> Result<Vec<Triangle>, SceneError> {
    load_obj_objects(path).map(|(tris, _)| tris)
}

/// [`load_obj`], also returning the file's objects: one [`ObjectSpan`] per
/// run of models with the same name (`o` and `g` start a model, and so does
/// a material change, which keeps the name), in file order, tiling the
/// triangle ids. A model without faces makes no span.
pub fn load_obj_objects(path: &Path) -> Result<(Vec<Triangle>, Vec<ObjectSpan>), SceneError> {
    let bytes = std::fs::read(path).map_err(|e| SceneError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    load_from(path, &bytes, path.parent())
}

/// [`load_obj`] on OBJ text already in memory; `name` stands for the path
/// in errors. Never panics, whatever the bytes. No material library is
/// read.
pub fn load_obj_bytes(name: &str, bytes: &[u8]) -> Result<Vec<Triangle>, SceneError> {
    load_from(Path::new(name), bytes, None).map(|(tris, _)| tris)
}

/// The name of the material [`write_obj_objects`] gives dielectric objects.
pub const DIELECTRIC_MATERIAL: &str = "volley_dielectric";
/// The name of the material it gives the other objects.
pub const OPAQUE_MATERIAL: &str = "volley_opaque";

/// Whether an MTL material is a dielectric: its illumination model turns
/// glass or refraction on (4: glass, ray-traced reflection; 6: refraction;
/// 7: refraction and Fresnel; 9: glass, no ray-traced reflection).
fn is_dielectric(material: &tobj::Material) -> bool {
    matches!(material.illumination_model, Some(4 | 6 | 7 | 9))
}

/// Reads the material library `file` named by an OBJ in `dir` (none
/// without a directory): tobj's loader, reading only plain files.
fn read_materials(dir: Option<&Path>, file: &Path) -> tobj::MTLLoadResult {
    let dir = dir.ok_or(tobj::LoadError::OpenFileFailed)?;
    let text = std::fs::read(dir.join(file)).map_err(|_| tobj::LoadError::OpenFileFailed)?;
    tobj::load_mtl_buf(&mut &text[..])
}

fn load_from(
    path: &Path,
    bytes: &[u8],
    dir: Option<&Path>,
) -> Result<(Vec<Triangle>, Vec<ObjectSpan>), SceneError> {
    let options = tobj::LoadOptions {
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    // tobj 4.0.5 computes `vt * 2 + 1` and `vn * 3 + 2` unchecked for a
    // relative texture-coordinate or normal index that points before the
    // first one (e.g. `f 1/-3 ...` after one `vt`) or a huge one, which
    // panics with overflow checks on (debug builds) and errors otherwise.
    // Such files are found before tobj sees them and get the rescan's error
    // (found by fuzzing: a caught panic still runs the panic hook, which
    // aborts under a fuzzer or with `panic = "abort"`).
    if has_overflowing_slot(bytes)
        && let Some(e) = rescan(path, bytes)
    {
        return Err(e);
    }
    // No error: every such slot is in a model without texture
    // coordinates or normals, which tobj skips without arithmetic.
    // catch_unwind turns any other panic inside tobj into a Parse error: no
    // input may panic the caller. The default panic hook still prints the
    // panic message to stderr.
    let parsed = std::panic::catch_unwind(|| {
        let mut reader = bytes;
        tobj::load_obj_buf(&mut reader, &options, |file| read_materials(dir, file))
    });
    let (models, materials) = match parsed {
        // A material library that could not be read or parsed marks nothing.
        Ok(Ok((models, materials))) => (models, materials.unwrap_or_default()),
        Ok(Err(e)) => return Err(locate_error(path, bytes, &e.to_string())),
        Err(_) => return Err(locate_error(path, bytes, "tobj panicked")),
    };

    let mut tris = Vec::new();
    let mut spans: Vec<ObjectSpan> = Vec::new();
    for model in &models {
        let first = tris.len() as u32;
        let mesh = &model.mesh;
        let vertex_count = mesh.positions.len() / 3;
        let vertex = |i: u32| -> Result<Vec3, SceneError> {
            // tobj already checks face indices against the file's vertices;
            // this guards the indexing below against a tobj bug. Here the
            // index is 1-based into the model's own (compacted) vertices.
            let i = i as usize;
            if i >= vertex_count {
                return Err(SceneError::IndexOutOfRange {
                    path: path.to_path_buf(),
                    model: model.name.clone(),
                    line: None,
                    index: i as i64 + 1,
                    vertex_count,
                });
            }
            Ok(Vec3::from_slice(&mesh.positions[3 * i..3 * i + 3]))
        };
        let faces = mesh.indices.chunks_exact(3);
        if !faces.remainder().is_empty() {
            return Err(SceneError::Parse {
                path: path.to_path_buf(),
                line: None,
                message: format!(
                    "model {:?}: tobj returned {} indices, not a multiple of 3",
                    model.name,
                    mesh.indices.len()
                ),
            });
        }
        for f in faces {
            let t = Triangle::new(vertex(f[0])?, vertex(f[1])?, vertex(f[2])?);
            if let Some(&bad) = t.vertices().iter().find(|v| !v.is_finite()) {
                return Err(SceneError::NonFinite {
                    path: path.to_path_buf(),
                    triangle: tris.len(),
                    model: model.name.clone(),
                    position: bad,
                });
            }
            tris.push(t);
        }
        let end = tris.len() as u32;
        let dielectric = mesh
            .material_id
            .and_then(|m| materials.get(m))
            .is_some_and(is_dielectric);
        match spans.last_mut() {
            _ if end == first => {}
            // An object is a dielectric only when all of its faces are.
            Some(last) if last.name == model.name && last.ids.end == first => {
                last.ids.end = end;
                last.dielectric &= dielectric;
            }
            _ => spans.push(ObjectSpan {
                dielectric,
                ..ObjectSpan::new(model.name.clone(), first..end)
            }),
        }
    }
    if tris.is_empty() {
        return Err(SceneError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok((tris, spans))
}

/// Writes the material library that [`write_obj_objects`] names: a glass
/// of index 1.5 (illumination model 7, refraction and Fresnel) for
/// dielectrics and a plain diffuse material for the rest.
pub fn write_materials(w: &mut impl Write) -> io::Result<()> {
    writeln!(w, "# materials written by volley")?;
    writeln!(w, "newmtl {DIELECTRIC_MATERIAL}")?;
    writeln!(w, "Kd 1 1 1\nNi 1.5\nd 1\nillum 7")?;
    writeln!(w, "newmtl {OPAQUE_MATERIAL}")?;
    writeln!(w, "Kd 0.8 0.8 0.8\nNi 1\nd 1\nillum 2")
}

/// Writes triangles as OBJ text: `v` lines (each distinct vertex once, by
/// bit pattern, in order of first use) then one `f` line per triangle, in
/// order. Floats are printed with `{}`, the shortest text that parses back to
/// the same f32, so [`load_obj`] of the output returns bit-identical
/// triangles in the same order (NaN and infinite vertices excepted, which
/// loading rejects). Writes many small lines: give it a `BufWriter` for a
/// file.
pub fn write_obj(tris: &[Triangle], w: &mut impl Write) -> io::Result<()> {
    write_obj_objects(tris, &[], None, w)
}

/// [`write_obj`] with an `o` line where each of `objects` starts, so that
/// [`load_obj_objects`] gives the same spans back (names are written as
/// they are: a name with a line break or an empty name does not survive).
///
/// With `mtllib` and a dielectric among `objects`, the file names that
/// material library and each object's material, [`DIELECTRIC_MATERIAL`] or
/// [`OPAQUE_MATERIAL`]; [`write_materials`] writes the library. The marks
/// then load back too.
pub fn write_obj_objects(
    tris: &[Triangle],
    objects: &[ObjectSpan],
    mtllib: Option<&str>,
    w: &mut impl Write,
) -> io::Result<()> {
    let mut index: HashMap<[u32; 3], usize> = HashMap::with_capacity(tris.len());
    let mut faces = Vec::with_capacity(tris.len());
    writeln!(w, "# {} triangles, written by volley", tris.len())?;
    let materials = mtllib.filter(|_| objects.iter().any(|o| o.dielectric));
    if let Some(lib) = materials {
        writeln!(w, "mtllib {lib}")?;
    }
    for t in tris {
        let mut f = [0usize; 3];
        for (slot, v) in f.iter_mut().zip(t.vertices()) {
            let key = v.to_array().map(f32::to_bits);
            let next = index.len() + 1;
            *slot = *index.entry(key).or_insert_with(|| next);
            if *slot == next {
                writeln!(w, "v {} {} {}", v.x, v.y, v.z)?;
            }
        }
        faces.push(f);
    }
    let mut starts = objects.iter().filter(|o| !o.ids.is_empty()).peekable();
    for (i, [a, b, c]) in faces.into_iter().enumerate() {
        while let Some(o) = starts.next_if(|o| o.ids.start as usize <= i) {
            writeln!(w, "o {}", o.name)?;
            if materials.is_some() {
                let m = if o.dielectric {
                    DIELECTRIC_MATERIAL
                } else {
                    OPAQUE_MATERIAL
                };
                writeln!(w, "usemtl {m}")?;
            }
        }
        writeln!(w, "f {a} {b} {c}")?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// Locating tobj's errors: a second pass over the text that follows tobj
// 4.0.5's rules line by line (the same tokenizing and number parsing) and
// returns the first error tobj would raise, with its line.

/// A face vertex as tobj resolves it: 0-based indices, `None` when the slot is
/// empty or resolves to tobj's "missing" marker.
struct FaceVertex {
    /// (index as written, resolved 0-based index)
    v: (i64, isize),
    vt: Option<(i64, isize)>,
    vn: Option<(i64, isize)>,
}

struct PendingFace {
    line: usize,
    model: String,
    verts: Vec<FaceVertex>,
}

#[derive(Default)]
struct Counts {
    v: usize,
    vt: usize,
    vn: usize,
}

/// The error of a file tobj rejected, with the line and details when the
/// rescan finds them; `fallback` (tobj's message) otherwise.
fn locate_error(path: &Path, bytes: &[u8], fallback: &str) -> SceneError {
    rescan(path, bytes).unwrap_or_else(|| SceneError::Parse {
        path: path.to_path_buf(),
        line: None,
        message: fallback.to_string(),
    })
}

/// Whether a face's texture or normal slot resolves to an index tobj's
/// unchecked `vt * 2 + 1` or `vn * 3 + 2` would overflow on: before the
/// first (relative index past the start; -1 is tobj's "missing" marker) or
/// huge. Counts `vt` and `vn` lines as tobj does; stops at the first line
/// that is not UTF-8, where tobj stops reading.
fn has_overflowing_slot(bytes: &[u8]) -> bool {
    if !bytes.contains(&b'/') {
        return false; // no face has texture or normal slots
    }
    let mut counts = Counts::default();
    for raw in bytes.split(|&b| b == b'\n') {
        let Ok(line) = std::str::from_utf8(raw) else {
            return false;
        };
        let mut words = line.split_whitespace();
        match words.next() {
            Some("vt") => counts.vt += 1,
            Some("vn") => counts.vn += 1,
            Some("f") | Some("l") => {
                let overflows = |s: Option<(i64, isize)>| {
                    s.is_some_and(|(_, r)| !(-1..=isize::MAX / 4).contains(&r))
                };
                if words
                    .filter_map(|t| parse_face_vertex(t, &counts))
                    .any(|fv| overflows(fv.vt) || overflows(fv.vn))
                {
                    return true;
                }
            }
            _ => {}
        }
    }
    false
}

/// The first error tobj would raise, following its rules, or `None`.
fn rescan(path: &Path, bytes: &[u8]) -> Option<SceneError> {
    let parse = |line: Option<usize>, message: String| {
        Some(SceneError::Parse {
            path: path.to_path_buf(),
            line,
            message,
        })
    };
    let mut counts = Counts::default();
    let mut pending: Vec<PendingFace> = Vec::new();
    let mut model = "unnamed_object".to_string();
    let mut line_no = 0;
    for raw in bytes.split(|&b| b == b'\n') {
        line_no += 1;
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let Ok(line) = std::str::from_utf8(raw) else {
            return parse(
                Some(line_no),
                "not UTF-8 text (is this a binary file?)".into(),
            );
        };
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                if let Err(m) = check_position(words) {
                    return parse(Some(line_no), m);
                }
                counts.v += 1;
            }
            Some("vt") => {
                if !floats_ok(words, 2) {
                    return parse(Some(line_no), "texture coordinate needs 2 numbers".into());
                }
                counts.vt += 1;
            }
            Some("vn") => {
                if !floats_ok(words, 3) {
                    return parse(Some(line_no), "normal needs 3 numbers".into());
                }
                counts.vn += 1;
            }
            Some("f") | Some("l") => {
                let mut verts = Vec::new();
                for token in words {
                    match parse_face_vertex(token, &counts) {
                        Some(fv) => verts.push(fv),
                        None => {
                            return parse(
                                Some(line_no),
                                format!(
                                    "bad face vertex {token:?} (expected v, v/vt, v//vn or v/vt/vn with integers)"
                                ),
                            );
                        }
                    }
                }
                pending.push(PendingFace {
                    line: line_no,
                    model: model.clone(),
                    verts,
                });
            }
            Some("o") | Some("g") => {
                if !pending.is_empty() {
                    if let Some(e) = check_faces(path, &pending, &counts) {
                        return Some(e);
                    }
                    pending.clear();
                }
                let first = line.chars().next().map_or(0, char::len_utf8);
                model = line[first..].trim().to_string();
                if model.is_empty() {
                    model = "unnamed_object".to_string();
                }
            }
            Some("usemtl") if line.split_once(' ').unwrap_or_default().1.trim().is_empty() => {
                return parse(Some(line_no), "usemtl without a material name".into());
            }
            _ => {}
        }
    }
    check_faces(path, &pending, &counts)
}

fn floats_ok<'a>(words: impl Iterator<Item = &'a str>, n: usize) -> bool {
    let mut words = words;
    (0..n).all(|_| words.next().is_some_and(|w| w.parse::<f32>().is_ok()))
}

/// tobj's `v` rule: three numbers, then nothing, a non-zero `w`, or three
/// colour components.
fn check_position<'a>(mut words: impl Iterator<Item = &'a str>) -> Result<(), String> {
    if !floats_ok(&mut words, 3) {
        return Err("vertex needs 3 numbers".into());
    }
    let extra: Vec<&str> = words.collect();
    match extra.len() {
        0 | 3 => Ok(()),
        1 => match extra[0].parse::<f32>() {
            Ok(w) => {
                if w == 0.0 {
                    Err("vertex has w = 0".into())
                } else {
                    Ok(())
                }
            }
            Err(_) => Err(format!("vertex has a bad w {:?}", extra[0])),
        },
        n => Err(format!("vertex has {} numbers (expected 3, 4 or 6)", n + 3)),
    }
}

/// tobj's face-vertex rule: up to three `/`-separated integers, negative ones
/// relative to the counts so far. `None` if tobj rejects the token.
fn parse_face_vertex(token: &str, counts: &Counts) -> Option<FaceVertex> {
    let mut slots: [Option<(i64, isize)>; 3] = [None; 3];
    for (k, part) in token.split('/').enumerate() {
        if k >= 3 {
            return None;
        }
        if part.is_empty() {
            continue;
        }
        let x: isize = part.parse().ok()?;
        let count = [counts.v, counts.vt, counts.vn][k] as isize;
        let resolved = if x < 0 { count + x } else { x - 1 };
        slots[k] = Some((x as i64, resolved));
    }
    // tobj stores an index of -1 as its "missing" marker: a texture or normal
    // slot that resolves to -1 is skipped; a position slot is out of range.
    let [v, vt, vn] = slots;
    let optional = |s: Option<(i64, isize)>| s.filter(|&(_, r)| r != -1);
    Some(FaceVertex {
        v: v.unwrap_or((0, -1)),
        vt: optional(vt),
        vn: optional(vn),
    })
}

/// The bounds checks tobj makes when a model ends: faces of one or two
/// vertices are skipped, an empty face is an invalid polygon, and each
/// vertex's position, texture and normal index must exist (texture and normal
/// indices only when the file has any so far).
fn check_faces(path: &Path, faces: &[PendingFace], counts: &Counts) -> Option<SceneError> {
    let in_range = |r: isize, n: usize| r >= 0 && (r as usize) < n;
    for f in faces {
        if f.verts.is_empty() {
            return Some(SceneError::Parse {
                path: path.to_path_buf(),
                line: Some(f.line),
                message: "face without vertices".into(),
            });
        }
        if f.verts.len() < 3 {
            continue;
        }
        for fv in &f.verts {
            if !in_range(fv.v.1, counts.v) {
                return Some(SceneError::IndexOutOfRange {
                    path: path.to_path_buf(),
                    model: f.model.clone(),
                    line: Some(f.line),
                    index: fv.v.0,
                    vertex_count: counts.v,
                });
            }
            let others = [
                (fv.vt, counts.vt, "texture coordinate"),
                (fv.vn, counts.vn, "normal"),
            ];
            for (slot, n, what) in others {
                let Some((written, r)) = slot else { continue };
                if n > 0 && !in_range(r, n) {
                    return Some(SceneError::Parse {
                        path: path.to_path_buf(),
                        line: Some(f.line),
                        message: format!(
                            "face uses {what} index {written}, but there are only {n}"
                        ),
                    });
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(s: &str) -> Result<Vec<Triangle>, SceneError> {
        load_obj_bytes("test.obj", s.as_bytes())
    }

    #[test]
    fn locates_the_line_of_a_bad_vertex() {
        let e = load("v 0 0 0\nv 1 0 0\nv 0 one 0\nf 1 2 3\n").unwrap_err();
        assert!(matches!(e, SceneError::Parse { line: Some(3), .. }), "{e}");
    }

    #[test]
    fn forward_references_inside_a_model_are_allowed() {
        // tobj checks indices when a model ends, against every vertex so far.
        let t = load("v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n").unwrap();
        assert_eq!(t.len(), 1);
        let e = load("v 0 0 0\nv 1 0 0\nf 1 2 3\no next\nv 0 1 0\n").unwrap_err();
        assert!(
            matches!(
                e,
                SceneError::IndexOutOfRange {
                    line: Some(3),
                    index: 3,
                    vertex_count: 2,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn relative_texcoord_before_the_first_is_a_parse_error() {
        let e = load("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/-3 2/-3 3/-3\n").unwrap_err();
        assert!(matches!(e, SceneError::Parse { line: Some(5), .. }), "{e}");
    }

    #[test]
    fn overflowing_texcoord_and_normal_indices_are_errors() {
        // Each once overflowed inside tobj (found by fuzzing).
        for text in [
            "v 1 1 0\nvt 1 1\nf 1 1/-10 /",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//9223372036854775807 2//1 3//1\n",
        ] {
            let e = load(text).unwrap_err();
            assert!(matches!(e, SceneError::Parse { line: Some(_), .. }), "{e}");
        }
        // Without any texture coordinates tobj ignores the slot: no error.
        let t = load("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/-5 2/-5 3/-5\n").unwrap();
        assert_eq!(t.len(), 1);
    }

    #[test]
    fn empty_face_is_a_parse_error() {
        let e = load("v 0 0 0\nf\n").unwrap_err();
        assert!(matches!(e, SceneError::Parse { line: Some(2), .. }), "{e}");
    }

    #[test]
    fn write_obj_dedups_by_bits() {
        let a = Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y);
        let b = Triangle::new(Vec3::new(-0.0, 0.0, 0.0), Vec3::Y, Vec3::X);
        let mut out = Vec::new();
        write_obj(&[a, b], &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 4);
        let back = load(&text).unwrap();
        assert_eq!(back, vec![a, b]);
        assert!(back[1].v0.x.is_sign_negative());
    }
}
