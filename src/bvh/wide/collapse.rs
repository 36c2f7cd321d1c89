//! A wide BVH from a binary one. Two ways to choose each wide node's
//! children among the binary node's descendants:
//!
//! - [`collapse_by_sah`] (what [`super::WideBvh`] builds): the children
//!   that minimise the SAH cost of the whole wide tree, found by dynamic
//!   programming over the binary tree (Ylitie, Karras and Laine 2017,
//!   "Efficient incoherent ray traversal on GPUs through compressed wide
//!   BVHs", the collapse obvhs's CWBVH makes), here with the binary
//!   tree's leaves kept as they are;
//! - [`collapse`]: take the binary node's two children and, while there
//!   are fewer than `N`, open the inner child of largest surface area into
//!   its two (the widening of Embree's BVH4/BVH8 builders, Wald et al.
//!   2008, "Getting rid of packets"), kept for the top level of two-level
//!   scenes.
//!
//! Either way the SAH tree it starts from already chose every split, and
//! leaves stay the binary tree's leaves, so both trees test the same
//! primitives in the same groups.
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
use crate::bvh::BuildParams;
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
    /// Binary node `node` as the root of a wide node's subtree.
    fn root(node: usize) -> Candidate {
        Candidate {
            node,
            sides: 0,
            axes: 0,
            depth: 0,
        }
    }

    /// The two children of this candidate's binary inner node, their paths
    /// extended by its split.
    fn split(&self, bin: &[Node]) -> [Candidate; 2] {
        let n = &bin[self.node];
        let axis = n.axis();
        [
            self.child(self.node + 1, axis, false),
            self.child(n.index as usize, axis, true),
        ]
    }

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
    let mut children = Children::EMPTY;
    for c in Candidate::root(root).split(bin) {
        children.push(c);
    }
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
        let [l, r] = children.items[i].split(bin);
        children.items.copy_within(i + 1..children.len, i + 2);
        children.items[i] = l;
        children.items[i + 1] = r;
        children.len += 1;
    }
    children
}

/// For every binary node, the SAH cost of the cheapest way to stand for
/// its subtree as at most `i` children of a wide node (`cost[n][i - 1]`),
/// and how (Ylitie, Karras and Laine 2017, "Efficient incoherent ray
/// traversal on GPUs through compressed wide BVHs", §3.1, with the
/// binary tree's leaves kept as they are):
///
/// - a leaf is one child, whatever `i`: `A(n) · B(n)`, its area times its
///   leaf tests;
/// - an inner node as one child is a wide node of its own, `A(n) ·
///   C_node` plus the cheapest distribution of its two subtrees over at
///   most `N` slots;
/// - as `i >= 2` children, the cheaper of `i - 1` children and a
///   distribution over exactly `i`: `min_k cost(left, k) + cost(right,
///   i - k)`.
///
/// Areas are absolute (not divided by the root's), so costs compare within
/// one tree only.
struct SahTable {
    arity: usize,
    /// `cost[n * arity + i - 1]`.
    cost: Vec<f32>,
    /// `split[n * arity + i - 1]`: the left subtree's share `k` of the
    /// cheapest distribution behind `cost(n, i)` (`i >= 2`), or 0 when `n`
    /// stays one child.
    split: Vec<u8>,
    /// Per inner node as a wide node (at least two children): the left
    /// subtree's share `k` of its cheapest distribution, the right subtree
    /// taking at most the rest of the `N` slots.
    node_split: Vec<u8>,
}

impl SahTable {
    fn new(bin: &[Node], arity: usize, params: &BuildParams) -> SahTable {
        let mut t = SahTable {
            arity,
            cost: vec![0.0; bin.len() * arity],
            split: vec![0; bin.len() * arity],
            node_split: vec![0; bin.len()],
        };
        // Children follow their parent (depth-first order): bottom up is
        // from the back.
        for n in (0..bin.len()).rev() {
            let node = &bin[n];
            let area = node.bounds().half_area();
            if node.is_leaf() {
                let c = area * params.leaf_tests(node.count() as usize);
                t.cost[n * arity..(n + 1) * arity].fill(c);
                continue;
            }
            let (l, r) = (n + 1, node.index as usize);
            // The cheapest distribution over exactly `j` children, j >= 2.
            let mut dist = [(f32::INFINITY, 0u8); 17];
            for (j, d) in dist.iter_mut().enumerate().take(arity + 1).skip(2) {
                for k in 1..j {
                    let c = t.at(l, k) + t.at(r, j - k);
                    if c < d.0 {
                        *d = (c, k as u8);
                    }
                }
            }
            let (mut best, mut best_j) = (f32::INFINITY, 2);
            for (j, d) in dist.iter().enumerate().take(arity + 1).skip(2) {
                if d.0 < best {
                    (best, best_j) = (d.0, j);
                }
            }
            t.node_split[n] = dist[best_j].1;
            t.cost[n * arity] = area * params.traversal_cost + best;
            for (i, &(c, k)) in dist.iter().enumerate().take(arity + 1).skip(2) {
                let fewer = t.at(n, i - 1);
                let at = n * arity + i - 1;
                if c < fewer {
                    (t.cost[at], t.split[at]) = (c, k);
                } else {
                    (t.cost[at], t.split[at]) = (fewer, t.split[at - 1]);
                }
            }
        }
        t
    }

    fn at(&self, n: usize, i: usize) -> f32 {
        self.cost[n * self.arity + i - 1]
    }

    /// The children that candidate `c` stands for as at most `i` of them,
    /// appended in depth-first (left-first) order.
    fn expand(&self, bin: &[Node], c: Candidate, i: usize, out: &mut Children) {
        let node = &bin[c.node];
        let k = if node.is_leaf() || i < 2 {
            0
        } else {
            self.split[c.node * self.arity + i - 1] as usize
        };
        if k == 0 {
            out.push(c);
            return;
        }
        // The left subtree as at most `k` children and the right as at
        // most `i - k`: at most `i`, and no dearer than the distribution
        // the table found (a subtree's cost falls with more children).
        let [left, right] = c.split(bin);
        self.expand(bin, left, k, out);
        self.expand(bin, right, i - k, out);
    }

    /// The children of the wide node over binary inner node `root`.
    fn open(&self, bin: &[Node], root: usize) -> Children {
        let mut out = Children::EMPTY;
        let k = self.node_split[root] as usize;
        let [left, right] = Candidate::root(root).split(bin);
        self.expand(bin, left, k, &mut out);
        self.expand(bin, right, self.arity - k, &mut out);
        out
    }
}

/// A wide node's children being formed, in place.
struct Children {
    items: [Candidate; 16],
    len: usize,
}

impl Children {
    const EMPTY: Children = Children {
        items: [Candidate {
            node: 0,
            sides: 0,
            axes: 0,
            depth: 0,
        }; 16],
        len: 0,
    };

    fn push(&mut self, c: Candidate) {
        self.items[self.len] = c;
        self.len += 1;
    }

    fn as_slice(&self) -> &[Candidate] {
        &self.items[..self.len]
    }
}

/// The wide tree over the binary tree `bin` (depth-first, as the builders
/// emit it), in depth-first order: a node's inner children come after it.
pub(crate) fn collapse<K: WideLanes>(bin: &[Node]) -> Result<Vec<WideNode<K>>, CollapseError> {
    collapse_with::<K>(bin, |b| open(bin, b, K::LANES))
}

/// The wide tree over `bin` whose nodes take the children that minimise
/// the SAH cost of the whole wide tree ([`SahTable`]), at the costs of
/// `params` (its node step and its leaf tests, [`BuildParams::leaf_tests`]).
pub(crate) fn collapse_by_sah<K: WideLanes>(
    bin: &[Node],
    params: &BuildParams,
) -> Result<Vec<WideNode<K>>, CollapseError> {
    let table = SahTable::new(bin, K::LANES, params);
    collapse_with::<K>(bin, |b| table.open(bin, b))
}

/// The wide tree over `bin`, `open` giving the children of the wide node
/// over each binary inner node.
fn collapse_with<K: WideLanes>(
    bin: &[Node],
    open: impl Fn(usize) -> Children,
) -> Result<Vec<WideNode<K>>, CollapseError> {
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
        let children = open(b);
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

    /// The SAH cost of a wide tree as [`SahTable`] counts it: every wide
    /// node's box area times `params.traversal_cost`, every leaf slot's area times its
    /// leaf tests.
    fn wide_cost<K: WideLanes>(nodes: &[WideNode<K>], params: &BuildParams) -> f64 {
        let mut sum = 0.0;
        for n in nodes {
            let b = n
                .slots()
                .fold(crate::aabb::Aabb::EMPTY, |b, s| b.union(&n.slot_bounds(s)));
            sum += f64::from(b.half_area() * params.traversal_cost);
            for s in n.slots() {
                if let Some(r) = n.handle(s).leaf_range() {
                    sum += f64::from(n.slot_bounds(s).half_area() * params.leaf_tests(r.len()));
                }
            }
        }
        sum
    }

    /// The cheapest wide tree over binary node `n`'s subtree, found by
    /// trying every set of at most `arity` descendants that covers it (a
    /// frontier) at every wide node: the optimum the table must reach.
    fn brute_force(bin: &[Node], n: usize, arity: usize, params: &BuildParams) -> f64 {
        // Every frontier of `n`'s subtree of at most `cap` members.
        fn frontiers(bin: &[Node], n: usize, cap: usize) -> Vec<Vec<usize>> {
            let mut out = vec![vec![n]];
            if !bin[n].is_leaf() && cap >= 2 {
                let (l, r) = (n + 1, bin[n].index as usize);
                for a in frontiers(bin, l, cap - 1) {
                    for b in frontiers(bin, r, cap - a.len()) {
                        out.push(a.iter().chain(&b).copied().collect());
                    }
                }
            }
            out
        }
        let (l, r) = (n + 1, bin[n].index as usize);
        let mut best = f64::INFINITY;
        for a in frontiers(bin, l, arity - 1) {
            for b in frontiers(bin, r, arity - a.len()) {
                let children: f64 = a
                    .iter()
                    .chain(&b)
                    .map(|&c| {
                        let node = &bin[c];
                        if node.is_leaf() {
                            f64::from(
                                node.bounds().half_area()
                                    * params.leaf_tests(node.count() as usize),
                            )
                        } else {
                            brute_force(bin, c, arity, params)
                        }
                    })
                    .sum();
                best = best.min(children);
            }
        }
        f64::from(bin[n].bounds().half_area() * params.traversal_cost) + best
    }

    /// Binary trees over random boxes, one to three per leaf.
    fn random_trees() -> Vec<Vec<Node>> {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        (0..40)
            .map(|i| {
                let count = 6 + i % 14;
                let boxes: Vec<crate::aabb::Aabb> = (0..count)
                    .map(|_| {
                        let c = glam::Vec3::new(next(), next(), next()) * 10.0;
                        let e = glam::Vec3::new(next(), next(), next()) * (0.1 + next());
                        crate::aabb::Aabb::new(c - e, c + e)
                    })
                    .collect();
                let params = crate::bvh::BuildParams {
                    max_leaf_size: 1 + i % 3,
                    ..crate::bvh::BuildParams::default()
                };
                crate::bvh::build::build_over_boxes(boxes.into_iter(), &params).nodes
            })
            .collect()
    }

    /// The SAH collapse reaches the optimum that trying every choice of
    /// children finds, for arities 4 and 8 and leaf blocks of 1 and 4, and
    /// is never dearer than the widening by largest area.
    #[test]
    fn the_sah_collapse_is_the_cheapest_wide_tree() {
        fn check<K: WideLanes>(bin: &[Node], params: &BuildParams) {
            let sah = collapse_by_sah::<K>(bin, params).unwrap();
            let greedy = collapse::<K>(bin).unwrap();
            let (got, worst) = (wide_cost(&sah, params), wide_cost(&greedy, params));
            let want = brute_force(bin, 0, K::LANES, params);
            assert!(
                (got - want).abs() <= 1e-5 * want,
                "{} wide: SAH collapse {got}, optimum {want}",
                K::LANES
            );
            assert!(
                got <= worst * (1.0 + 1e-6),
                "SAH collapse {got} over greedy {worst}"
            );
        }
        for bin in random_trees().iter().filter(|b| !b[0].is_leaf()) {
            for leaf_block in [1, 4] {
                for node in [0.5, 1.0, 3.0] {
                    let params = BuildParams {
                        traversal_cost: node,
                        leaf_block,
                        ..BuildParams::default()
                    };
                    check::<wide::f32x4>(bin, &params);
                    check::<wide::f32x8>(bin, &params);
                }
            }
        }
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
