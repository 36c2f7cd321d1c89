//! The kd-tree's invariants, checked against the primitives by brute force,
//! for the tests.

use super::{KdClip, KdTree};
use crate::aabb::Aabb;
use crate::geometry::Intersector;

impl<P: KdClip, I: Intersector<P>> KdTree<P, I> {
    /// Checks that:
    /// - every node but the root is the child of exactly one inner node,
    ///   children come in adjacent pairs, and the depth stays within the
    ///   limit;
    /// - every split plane lies inside its node's voxel;
    /// - every leaf lists each primitive that meets its voxel padded by
    ///   [`KdTree::pad`] (by the exact overlap test of the grids, not the
    ///   build's clipping), and nothing that misses the voxel padded twice;
    /// - the leaf entries and the stats agree.
    pub fn check_invariants(&self, prims: &[P]) -> Result<(), String> {
        let mut parent = vec![u32::MAX; self.nodes.len()];
        let mut stack = vec![(0u32, self.unpadded_root(), 0u32)];
        let (mut leaves, mut entries) = (0usize, 0usize);
        while let Some((i, voxel, depth)) = stack.pop() {
            let n = self.nodes[i as usize];
            if depth > self.stats.depth_limit {
                return Err(format!("node {i} at depth {depth}, beyond the limit"));
            }
            if n.is_leaf() {
                leaves += 1;
                let items = n.items();
                if items.end > self.leaves.len() {
                    return Err(format!("leaf {i}: entries {items:?} out of range"));
                }
                entries += items.len();
                let listed: Vec<u32> = self.leaves.ids[items].to_vec();
                let padded = Aabb::new(voxel.min - self.pad, voxel.max + self.pad);
                let wide = Aabb::new(voxel.min - 2.0 * self.pad, voxel.max + 2.0 * self.pad);
                for (id, p) in prims.iter().enumerate() {
                    let meets = p.overlaps_box(&padded);
                    let is_listed = listed.contains(&(id as u32));
                    if meets && !is_listed {
                        return Err(format!(
                            "leaf {i}: primitive {id} meets the padded voxel {padded:?} but is not listed"
                        ));
                    }
                    if is_listed && !p.overlaps_box(&wide) {
                        return Err(format!(
                            "leaf {i}: primitive {id} is listed but misses the voxel {voxel:?}"
                        ));
                    }
                }
                continue;
            }
            let (a, split, c) = (n.axis(), n.split(), n.first_child());
            if !(split > voxel.min[a] && split < voxel.max[a]) {
                return Err(format!(
                    "node {i}: split {split} on axis {a} outside {voxel:?}"
                ));
            }
            if c as usize + 1 >= self.nodes.len() {
                return Err(format!("node {i}: children at {c} out of range"));
            }
            for k in [c, c + 1] {
                if parent[k as usize] != u32::MAX || k == 0 {
                    return Err(format!("node {k} has two parents"));
                }
                parent[k as usize] = i;
            }
            let (mut below, mut above) = (voxel, voxel);
            below.max[a] = split;
            above.min[a] = split;
            stack.push((c, below, depth + 1));
            stack.push((c + 1, above, depth + 1));
        }
        if let Some(k) = (1..self.nodes.len()).find(|&k| parent[k] == u32::MAX) {
            return Err(format!("node {k} is unreachable"));
        }
        let s = &self.stats;
        if leaves != s.leaves || entries != s.references || entries != self.leaves.len() {
            return Err(format!(
                "{leaves} leaves and {entries} entries walked, stats say {} and {}, {} stored",
                s.leaves,
                s.references,
                self.leaves.len()
            ));
        }
        Ok(())
    }

    /// The root voxel without its pad.
    fn unpadded_root(&self) -> Aabb {
        Aabb::new(self.bounds.min + self.pad, self.bounds.max - self.pad)
    }
}
