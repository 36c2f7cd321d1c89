//! A wide BVH from a binary one: each wide node takes the binary node's two
//! children and, while it has fewer than `N`, opens the inner child of
//! largest surface area into its two (the widening of Embree's BVH4/BVH8
//! builders, Wald et al. 2008, "Getting rid of packets"; the SAH tree it
//! starts from already chose every split). Leaves stay the binary tree's
//! leaves, so both trees test the same primitives in the same groups.
//!
//! The children of a wide node are the leaves of a binary subtree, and
//! each keeps its path down that subtree: at every level, the split axis
//! and the side taken. A ray of octant `o` visits two children in the
//! order that the notes' sign order gives at the split where their paths
//! part: the left side first when the ray's direction is positive on that
//! split's axis. Those ranks are precomputed per node for all 8 octants, so
//! the wide tree visits its children in the order the binary sign-ordered
//! traversal would visit them, with no sorting by distance.

use super::node::{Handle, RankWord, WideLanes, WideNode};
use crate::bvh::node::Node;

/// A child of a wide node being formed: a binary node and its path from the
/// wide node's binary root (`sides` bit `d`: the side taken at depth `d`,
/// 1 = right; `axes` bits `2d..2d + 2`: that split's axis).
#[derive(Clone, Copy, Debug)]
struct Candidate {
    node: usize,
    sides: u16,
    axes: u32,
    depth: u8,
}

impl Candidate {
    fn child(&self, node: usize, axis: usize, right: bool) -> Candidate {
        let d = self.depth as u32;
        Candidate {
            node,
            sides: self.sides | (right as u16) << d,
            axes: self.axes | (axis as u32) << (2 * d),
            depth: self.depth + 1,
        }
    }

    /// The child's place in the sign order of a ray of `octant`, as a key:
    /// at the split where two children's paths part, the side that the
    /// ray's sign on that split's axis names comes first, so with each
    /// level's side flipped when the ray is negative on its axis, and the
    /// shallowest level most significant, the smaller key comes first.
    /// Keys of two children of one wide node always differ (neither path is
    /// a prefix of the other).
    fn key(&self, octant: usize) -> u16 {
        let mut flip = 0u16;
        for d in 0..self.depth as u32 {
            let axis = (self.axes >> (2 * d)) & 3;
            flip |= (((octant >> axis) & 1) as u16) << d;
        }
        (self.sides ^ flip).reverse_bits()
    }
}

/// Why a binary tree cannot be widened.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum CollapseError {
    /// A leaf with more primitives than a wide leaf holds.
    LeafTooLarge { count: usize },
    /// A leaf starting beyond the handle's 27-bit primitive index.
    TooManyPrimitives { first: usize },
}

fn leaf_handle(node: &Node) -> Result<Handle, CollapseError> {
    let (first, count) = (node.index as usize, node.count() as usize);
    if count > Handle::MAX_LEAF {
        return Err(CollapseError::LeafTooLarge { count });
    }
    if first >= Handle::MAX_FIRST {
        return Err(CollapseError::TooManyPrimitives { first });
    }
    Ok(Handle::leaf(first, count))
}

/// The children a wide node over binary inner node `root` takes, in
/// depth-first (left-first) order: at most `arity` (at most 16).
fn open(bin: &[Node], root: usize, arity: usize) -> Children {
    let split = |c: &Candidate| {
        let n = &bin[c.node];
        let axis = n.axis();
        [
            c.child(c.node + 1, axis, false),
            c.child(n.index as usize, axis, true),
        ]
    };
    let base = Candidate {
        node: root,
        sides: 0,
        axes: 0,
        depth: 0,
    };
    let mut children = Children {
        items: [base; 16],
        len: 2,
    };
    children.items[..2].copy_from_slice(&split(&base));
    while children.len < arity {
        // The inner child of largest surface area (the first on ties).
        let widest = children
            .as_slice()
            .iter()
            .enumerate()
            .filter(|(_, c)| !bin[c.node].is_leaf())
            .map(|(i, c)| (i, bin[c.node].bounds().half_area()))
            .fold(None, |best: Option<(usize, f32)>, (i, a)| match best {
                Some((_, b)) if b >= a => best,
                _ => Some((i, a)),
            });
        let Some((i, _)) = widest else { break };
        let [l, r] = split(&children.items[i]);
        children.items.copy_within(i + 1..children.len, i + 2);
        children.items[i] = l;
        children.items[i + 1] = r;
        children.len += 1;
    }
    children
}

/// A wide node's children being formed, in place.
struct Children {
    items: [Candidate; 16],
    len: usize,
}

impl Children {
    fn as_slice(&self) -> &[Candidate] {
        &self.items[..self.len]
    }
}

/// The wide tree over the binary tree `bin` (depth-first, as the builders
/// emit it), in depth-first order: a node's inner children come after it.
pub(crate) fn collapse<K: WideLanes>(bin: &[Node]) -> Result<Vec<WideNode<K>>, CollapseError> {
    let Some(root) = bin.first() else {
        return Ok(Vec::new());
    };
    let mut out: Vec<WideNode<K>> = Vec::with_capacity(bin.len() / (K::LANES - 1) + 1);
    if root.is_leaf() {
        let mut node = WideNode::empty();
        node.set(0, &root.bounds(), leaf_handle(root)?);
        out.push(node);
        return Ok(out);
    }
    // (binary inner node, the wide node and slot to point at it).
    let mut stack: Vec<(usize, Option<(usize, usize)>)> = vec![(0, None)];
    while let Some((b, parent)) = stack.pop() {
        let me = out.len();
        if let Some((p, slot)) = parent {
            K::ids_set_lane(&mut out[p].child, slot, Handle::node(me).0);
        }
        let children = open(bin, b, K::LANES);
        let children = children.as_slice();
        let mut node = WideNode::<K>::empty();
        for (slot, c) in children.iter().enumerate() {
            let n = &bin[c.node];
            let handle = if n.is_leaf() {
                leaf_handle(n)?
            } else {
                Handle::EMPTY // patched when the child is emitted
            };
            node.set(slot, &n.bounds(), handle);
        }
        for (octant, word) in node.ranks.iter_mut().enumerate() {
            *word = ranks::<K>(children, octant);
        }
        out.push(node);
        for (slot, c) in children.iter().enumerate().rev() {
            if !bin[c.node].is_leaf() {
                stack.push((c.node, Some((me, slot))));
            }
        }
    }
    Ok(out)
}

/// Each child's place in the sign order of `octant`.
fn ranks<K: WideLanes>(children: &[Candidate], octant: usize) -> K::Ranks {
    let mut keys = [0u16; 16];
    let keys = &mut keys[..children.len()];
    for (k, c) in keys.iter_mut().zip(children) {
        *k = c.key(octant);
    }
    let mut word = K::Ranks::ZERO;
    for (slot, &k) in keys.iter().enumerate() {
        word = word.with(slot, keys.iter().filter(|&&o| o < k).count());
    }
    word
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sign order stated directly: at the split where the two paths
    /// part, `a` comes first when its side there is the one the ray's sign
    /// on that split's axis names (left for a positive direction).
    fn before(a: &Candidate, b: &Candidate, octant: usize) -> bool {
        let d = (a.sides ^ b.sides).trailing_zeros();
        let axis = (a.axes >> (2 * d)) & 3;
        let negative = (octant >> axis) & 1 == 1;
        let a_right = (a.sides >> d) & 1 == 1;
        a_right == negative
    }

    /// The leaves of an unbalanced binary tree (depths 2 to 5), with the
    /// split axes varying by level and position.
    fn leaves() -> Vec<Candidate> {
        let mut out = Vec::new();
        let mut stack = vec![Candidate {
            node: 0,
            sides: 0,
            axes: 0,
            depth: 0,
        }];
        while let Some(c) = stack.pop() {
            let split = c.depth < 2 || (c.depth < 5 && c.node % 3 != 2);
            if !split {
                out.push(c);
                continue;
            }
            let axis = (c.node + c.depth as usize) % 3;
            stack.push(c.child(2 * c.node + 2, axis, true));
            stack.push(c.child(2 * c.node + 1, axis, false));
        }
        out
    }

    #[test]
    fn keys_order_children_as_the_sign_order_does() {
        let children = leaves();
        let depths: Vec<u8> = children.iter().map(|c| c.depth).collect();
        assert!(depths.contains(&2) && depths.contains(&5), "{depths:?}");
        for octant in 0..8 {
            for a in &children {
                for b in children.iter().filter(|b| b.node != a.node) {
                    assert_eq!(
                        a.key(octant) < b.key(octant),
                        before(a, b, octant),
                        "octant {octant}, nodes {} and {}",
                        a.node,
                        b.node
                    );
                }
            }
        }
    }
}
