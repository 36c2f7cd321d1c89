//! Indexed meshes and the closed solids of the stress suite.
//!
//! A closed mesh is watertight only if neighbouring triangles hold *exactly*
//! the same vertices, so every solid here is built as shared vertices
//! (computed once in f64, placed, rounded to f32 once) and faces indexing
//! them. [`IndexedMesh::triangles`] turns the faces into triangles and
//! rejects bad input with an error naming the face.

use crate::geometry::{GeometryError, Triangle, validate_all};
use glam::{DVec3, Vec3};
use std::collections::HashMap;

/// Vertices and triangles as indices into them.
#[derive(Clone, Debug, PartialEq)]
pub struct IndexedMesh {
    pub vertices: Vec<Vec3>,
    pub faces: Vec<[u32; 3]>,
}

/// Why an indexed mesh cannot become triangles.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error(
        "triangle {triangle}: vertex index {index} out of range (the mesh has {vertex_count} vertices)"
    )]
    IndexOutOfRange {
        triangle: usize,
        index: u32,
        vertex_count: usize,
    },
    #[error(transparent)]
    Geometry(#[from] GeometryError),
}

impl IndexedMesh {
    /// The faces as triangles, in face order. Fails on the first face with
    /// an index out of range, then on the first triangle with a NaN or
    /// infinite vertex, or when there are more than `u32::MAX` faces.
    pub fn triangles(&self) -> Result<Vec<Triangle>, MeshError> {
        let n = self.vertices.len();
        for (triangle, face) in self.faces.iter().enumerate() {
            if let Some(&index) = face.iter().find(|&&i| i as usize >= n) {
                return Err(MeshError::IndexOutOfRange {
                    triangle,
                    index,
                    vertex_count: n,
                });
            }
        }
        let tris: Vec<Triangle> = self
            .faces
            .iter()
            .map(|f| {
                let v = |k: usize| self.vertices[f[k] as usize];
                Triangle::new(v(0), v(1), v(2))
            })
            .collect();
        validate_all(&tris)?;
        Ok(tris)
    }
}

/// Where a solid is placed: `p ↦ offset + scale · p`, in f64, rounded to
/// f32 once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    pub offset: DVec3,
    pub scale: f64,
}

impl Placement {
    pub const IDENTITY: Placement = Placement {
        offset: DVec3::ZERO,
        scale: 1.0,
    };

    pub fn place(&self, p: DVec3) -> Vec3 {
        (self.offset + p * self.scale).as_vec3()
    }
}

/// The shape of a closed solid, for points strictly inside it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Interior {
    /// Convex around this (unplaced) centre.
    Convex { center: DVec3 },
    /// A torus around the Y axis through `center`: points on its core circle
    /// of radius `major` are inside.
    Torus { center: DVec3, major: f64 },
}

/// A closed (watertight, every edge shared by exactly two faces) solid.
#[derive(Clone, Debug)]
pub struct ClosedSolid {
    pub name: &'static str,
    pub mesh: IndexedMesh,
    pub interior: Interior,
    pub placement: Placement,
}

impl ClosedSolid {
    /// The triangles (the generators make valid meshes).
    pub fn triangles(&self) -> Vec<Triangle> {
        self.mesh
            .triangles()
            .expect("generated closed meshes are valid")
    }

    /// A point strictly inside the solid, near the direction of `target`
    /// (for a torus: on the core circle at the target's angle), placed and
    /// rounded like the vertices.
    pub fn inside_towards(&self, target: Vec3) -> Vec3 {
        let p = self.placement;
        match self.interior {
            Interior::Convex { center } => p.place(center),
            Interior::Torus { center, major } => {
                let local = (target.as_dvec3() - p.offset) / p.scale - center;
                let angle = local.z.atan2(local.x);
                p.place(center + DVec3::new(major * angle.cos(), 0.0, major * angle.sin()))
            }
        }
    }

    /// Whether straight lines from outside through surface points towards
    /// [`Interior::Convex`]'s centre enter the solid there (convex solids).
    pub fn is_convex(&self) -> bool {
        matches!(self.interior, Interior::Convex { .. })
    }

    /// The placed centre of a convex solid, or of the torus.
    pub fn center(&self) -> Vec3 {
        match self.interior {
            Interior::Convex { center } | Interior::Torus { center, .. } => {
                self.placement.place(center)
            }
        }
    }
}

/// An icosphere of radius 1 around the origin: the icosahedron, each face
/// split into four `subdiv` times, one shared vertex per edge midpoint.
pub fn icosphere(subdiv: u32, placement: Placement) -> ClosedSolid {
    let (verts, faces) = crate::scene::unit_icosphere(subdiv);
    let faces = faces.iter().map(|f| f.map(|i| i as u32)).collect();
    ClosedSolid {
        name: "icosphere",
        mesh: IndexedMesh {
            vertices: verts.iter().map(|&v| placement.place(v)).collect(),
            faces,
        },
        interior: Interior::Convex {
            center: DVec3::ZERO,
        },
        placement,
    }
}

/// The cube `[-1, 1]³` with each face an `n × n` lattice of quads (two
/// triangles each); lattice points on the cube's edges are shared by the
/// faces that meet there.
pub fn tessellated_cube(n: u32, placement: Placement) -> ClosedSolid {
    let n = n.max(1);
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut verts = Vec::new();
    let mut vertex = |l: [u32; 3]| {
        *index.entry(l).or_insert_with(|| {
            let c = |i: u32| 2.0 * i as f64 / n as f64 - 1.0;
            verts.push(placement.place(DVec3::new(c(l[0]), c(l[1]), c(l[2]))));
            verts.len() as u32 - 1
        })
    };
    let mut faces = Vec::new();
    for axis in 0..3 {
        for side in [0, n] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            for i in 0..n {
                for j in 0..n {
                    let at = |di: u32, dj: u32| {
                        let mut l = [0u32; 3];
                        l[axis] = side;
                        l[u] = i + di;
                        l[v] = j + dj;
                        l
                    };
                    let (a, b, c, d) = (
                        vertex(at(0, 0)),
                        vertex(at(1, 0)),
                        vertex(at(1, 1)),
                        vertex(at(0, 1)),
                    );
                    faces.push([a, b, c]);
                    faces.push([a, c, d]);
                }
            }
        }
    }
    ClosedSolid {
        name: "cube",
        mesh: IndexedMesh {
            vertices: verts,
            faces,
        },
        interior: Interior::Convex {
            center: DVec3::ZERO,
        },
        placement,
    }
}

/// A torus around the Y axis, major radius 1, minor radius `minor`, `rings`
/// rings of `sides` vertices each (2 · rings · sides triangles).
pub fn torus(rings: u32, sides: u32, minor: f64, placement: Placement) -> ClosedSolid {
    let (nu, nv) = (rings.max(3), sides.max(3));
    let tau = std::f64::consts::TAU;
    let mut verts = Vec::with_capacity((nu * nv) as usize);
    for i in 0..nu {
        let (su, cu) = (tau * i as f64 / nu as f64).sin_cos();
        for j in 0..nv {
            let (sv, cv) = (tau * j as f64 / nv as f64).sin_cos();
            let r = 1.0 + minor * cv;
            verts.push(placement.place(DVec3::new(r * cu, minor * sv, r * su)));
        }
    }
    let id = |i: u32, j: u32| (i % nu) * nv + (j % nv);
    let mut faces = Vec::with_capacity((2 * nu * nv) as usize);
    for i in 0..nu {
        for j in 0..nv {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            faces.push([a, b, c]);
            faces.push([a, c, d]);
        }
    }
    ClosedSolid {
        name: "torus",
        mesh: IndexedMesh {
            vertices: verts,
            faces,
        },
        interior: Interior::Torus {
            center: DVec3::ZERO,
            major: 1.0,
        },
        placement,
    }
}

/// The edges of a mesh shared by exactly two faces, as vertex index pairs
/// (each once), in a deterministic order.
pub fn shared_edges(mesh: &IndexedMesh) -> Vec<[u32; 2]> {
    let mut count: HashMap<(u32, u32), u32> = HashMap::new();
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *count.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let mut edges: Vec<[u32; 2]> = count
        .into_iter()
        .filter(|&(_, c)| c == 2)
        .map(|((a, b), _)| [a, b])
        .collect();
    edges.sort_unstable();
    edges
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_closed(s: &ClosedSolid) {
        let edges = shared_edges(&s.mesh);
        let mut all: HashMap<(u32, u32), u32> = HashMap::new();
        for f in &s.mesh.faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                *all.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        assert!(
            all.values().all(|&c| c == 2),
            "{}: every edge twice",
            s.name
        );
        assert_eq!(edges.len(), all.len());
        // Euler characteristic: 2 for the sphere and cube, 0 for the torus.
        let chi = s.mesh.vertices.len() as i64 - all.len() as i64 + s.mesh.faces.len() as i64;
        let expected = if s.is_convex() { 2 } else { 0 };
        assert_eq!(chi, expected, "{}", s.name);
    }

    #[test]
    fn solids_are_closed() {
        assert_closed(&icosphere(2, Placement::IDENTITY));
        assert_closed(&tessellated_cube(4, Placement::IDENTITY));
        assert_closed(&torus(24, 12, 0.3, Placement::IDENTITY));
    }

    #[test]
    fn bad_indices_and_vertices_are_errors_naming_the_face() {
        let mut m = IndexedMesh {
            vertices: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            faces: vec![[0, 1, 2], [0, 2, 3]],
        };
        assert_eq!(
            m.triangles(),
            Err(MeshError::IndexOutOfRange {
                triangle: 1,
                index: 3,
                vertex_count: 3
            })
        );
        m.faces[1] = [2, 1, 0];
        m.vertices[2].z = f32::INFINITY;
        assert_eq!(
            m.triangles(),
            Err(MeshError::Geometry(GeometryError::NonFinite { index: 0 }))
        );
        m.vertices[2].z = 0.0;
        assert_eq!(m.triangles().unwrap().len(), 2);
    }
}
