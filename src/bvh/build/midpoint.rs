//! The Utah notes' BVH builder: split the node's box at its midpoint on an
//! axis that cycles x → y → z with depth, moving primitives whose centre lies
//! below the pivot to the front in one pass (the notes' `qsplit`).
//!
//! The notes leave open what happens when every primitive falls on one side
//! of the pivot. Here, in order: try the other two axes at the box midpoint;
//! then the midpoint of the *centroid* box on the cycling axis and the others
//! (which separates distinct centroids unless they are adjacent floats); and
//! if that fails too (all centroids identical, or nearly), split by count.
//! So the builder always terminates and never
//! makes an empty node. Ranges of at most `max_leaf_size` become leaves
//! (with 1, exactly the notes' one-surface leaves).

use super::prim_ref::PrimRef;
use super::{BuildParams, Decision, Range, median_split};

/// `qsplit`: partitions `refs` so that centres below `pivot` on `axis` come
/// first; returns how many did.
fn qsplit(refs: &mut [PrimRef], axis: usize, pivot: f32) -> usize {
    let mut mid = 0;
    for i in 0..refs.len() {
        if refs[i].center()[axis] < pivot {
            refs.swap(i, mid);
            mid += 1;
        }
    }
    mid
}

pub(crate) fn decide(range: &mut Range, params: &BuildParams) -> Decision {
    let count = range.refs.len();
    if count <= params.max_leaf_size.max(1) {
        return Decision::Leaf;
    }
    let axes = [range.axis, (range.axis + 1) % 3, (range.axis + 2) % 3];
    for pivot in [range.bounds.center(), range.centers.center()] {
        for &axis in &axes {
            let mid = qsplit(range.refs, axis, pivot[axis]);
            if mid > 0 && mid < count {
                return Decision::Split {
                    mid,
                    axis,
                    sides: None,
                };
            }
        }
    }
    // Every centre identical (to f32 precision): split by count.
    median_split(range.refs, &range.centers)
}
