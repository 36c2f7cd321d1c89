//! The wide node with quantized child boxes: each child's planes as 8-bit
//! offsets from the node's box, in steps of a power of two per axis, as in
//! Ylitie, Karras and Laine 2017 ("Efficient incoherent ray traversal on
//! GPUs through compressed wide BVHs", the CWBVH), after the
//! reduced-precision boxes of Mahovsky 2005. An 8-wide node takes 128
//! bytes (two cache lines) instead of 256, a 16-wide one 256 instead of
//! 512.
//!
//! Layout (asserted at compile time):
//!
//! | field      | what                                                          |
//! |------------|---------------------------------------------------------------|
//! | `child`    | per slot, a [`Handle`], as in [`WideNode`]                    |
//! | `ranks`    | per ray-direction octant, each slot's visiting rank, as in [`WideNode`] |
//! | `origin`   | the node's box minimum, in f32                                |
//! | `exponent` | per axis `e`: the step is `2^e`                               |
//! | `live`     | the occupied slots, one bit each                              |
//! | `q`        | `q[0][a]`: the children's minima on axis `a` in steps, one byte each; `q[1][a]` their maxima |
//!
//! A plane decodes as `q · 2^e + origin`, the product exact (8 bits times
//! a power of two, unless it overflows) and the sum rounded once, in one
//! fused multiply-add. The quantizer picks, per plane, the step whose
//! decoded value is the nearest one on the outside (at most the child's
//! minimum, at least its maximum), checked on the decoded value itself,
//! fused and unfused. The decoded
//! box therefore contains the child's box, and the slab test on it, the
//! very operations of [`WideNode::intersect`], enters every child the
//! full-precision node enters, at an entry distance no greater: a ray
//! visits a superset of the full tree's nodes, tests every leaf that could
//! hold its hit, and finds the same closest hit, bit for bit, with the
//! watertight test (tested against the full-precision tree).

use super::node::{Handle, WideLanes, WideNode, slab_test, wide_node_layout};
use crate::aabb::Aabb;
use crate::ray::Ray;
use glam::Vec3;
use wide::{f32x8, f32x16, i16x8, i32x8, u8x16};

/// The steps of a plane: the largest is `u8::MAX`.
const STEPS: u8 = u8::MAX;

/// A node arity whose nodes can be quantized: its bytes per axis and its
/// mask of live slots.
pub trait QuantLanes: WideLanes {
    /// One byte per slot.
    type Bytes: Copy + Send + Sync + std::fmt::Debug + AsRef<[u8]> + AsMut<[u8]>;
    /// One bit per slot.
    type Live: Copy + Send + Sync + std::fmt::Debug + Into<u32> + TryFrom<u32>;
    const NO_BYTES: Self::Bytes;
    /// The bytes as lanes, each the integer it holds.
    fn from_bytes(bytes: &Self::Bytes) -> Self;
    /// The planes of `bytes` steps of `step` from `origin`: `q · step +
    /// origin`, fused where the build has FMA.
    fn decode(bytes: &Self::Bytes, step: Self, origin: Self) -> Self;
}

/// Eight bytes widened to 32-bit lanes: one zero-extension of a 64-bit
/// load (`vpmovzxbw` and `vpmovsxwd` on x86, which LLVM fuses into one
/// `vpmovzxbd`).
#[inline(always)]
fn widen(b: &[u8; 8]) -> i32x8 {
    let mut x = [0u8; 16];
    x[..8].copy_from_slice(b);
    i32x8::from_i16x8(i16x8::from_u8x16_low(u8x16::from(x)))
}

impl QuantLanes for f32x8 {
    type Bytes = [u8; 8];
    type Live = u8;
    const NO_BYTES: [u8; 8] = [0; 8];
    #[inline(always)]
    fn from_bytes(b: &[u8; 8]) -> f32x8 {
        f32x8::from_i32x8(widen(b))
    }
    #[inline(always)]
    fn decode(b: &[u8; 8], step: f32x8, origin: f32x8) -> f32x8 {
        Self::from_bytes(b).mul_add(step, origin)
    }
}

impl QuantLanes for f32x16 {
    type Bytes = [u8; 16];
    type Live = u16;
    const NO_BYTES: [u8; 16] = [0; 16];
    #[inline(always)]
    fn from_bytes(b: &[u8; 16]) -> f32x16 {
        let half = |h: usize| {
            let bytes: &[u8; 8] = b[8 * h..8 * h + 8].try_into().expect("8 bytes");
            f32x8::from_i32x8(widen(bytes)).to_array()
        };
        let (lo, hi) = (half(0), half(1));
        f32x16::from(std::array::from_fn::<f32, 16, _>(|i| {
            if i < 8 { lo[i] } else { hi[i - 8] }
        }))
    }
    #[inline(always)]
    fn decode(b: &[u8; 16], step: f32x16, origin: f32x16) -> f32x16 {
        Self::from_bytes(b).mul_add(step, origin)
    }
}

/// A node of `K::LANES` children with quantized boxes.
#[repr(C, align(64))]
pub struct QuantNode<K: QuantLanes> {
    pub child: K::Ids,
    pub ranks: [K::Ranks; 8],
    pub origin: [f32; 3],
    pub exponent: [i8; 3],
    pub live: K::Live,
    pub q: [[K::Bytes; 3]; 2],
}

impl<K: QuantLanes> Clone for QuantNode<K> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<K: QuantLanes> Copy for QuantNode<K> {}

const _: () = assert!(std::mem::size_of::<QuantNode<f32x8>>() == 128);
const _: () = assert!(std::mem::size_of::<QuantNode<f32x16>>() == 256);

/// `2^e`, for `e` in `-126..=127` (a normal f32, exact).
#[inline(always)]
fn step(e: i8) -> f32 {
    f32::from_bits(((i32::from(e) + 127) as u32) << 23)
}

/// A plane's value from its step count, as the kernel decodes it: `q · 2^e
/// + origin` in one fused multiply-add where the build has FMA, else a
/// product and a sum. The product is exact unless it overflows, so the two
/// differ only then; the quantizer holds every plane to both
/// ([`decode_range`]), so its boxes are conservative on either build.
#[inline(always)]
fn decode_range(q: u8, origin: f32, e: i8) -> (f32, f32) {
    let fused = f32::from(q).mul_add(step(e), origin);
    let unfused = f32::from(q) * step(e) + origin;
    (fused.min(unfused), fused.max(unfused))
}

/// The least a plane of `q` steps may decode to.
fn decode_low(q: u8, origin: f32, e: i8) -> f32 {
    decode_range(q, origin, e).0
}

/// The most a plane of `q` steps may decode to.
fn decode_high(q: u8, origin: f32, e: i8) -> f32 {
    decode_range(q, origin, e).1
}

/// The exponent of the steps on one axis of a node spanning `lo..=hi`:
/// the smallest whose last step reaches `hi`.
fn axis_exponent(lo: f32, hi: f32) -> i8 {
    let extent = f64::from(hi) - f64::from(lo);
    let mut e = if extent > 0.0 {
        (extent / f64::from(STEPS))
            .log2()
            .ceil()
            .clamp(-126.0, 127.0) as i8
    } else {
        -126
    };
    while e < 127 && decode_low(STEPS, lo, e) < hi {
        e += 1;
    }
    e
}

/// The step count whose decoded value is the greatest at most `min`.
fn quantize_min(min: f32, origin: f32, e: i8) -> u8 {
    let guess = ((f64::from(min) - f64::from(origin)) / f64::from(step(e))).floor();
    let mut q = guess.clamp(0.0, f64::from(STEPS)) as u8;
    while q > 0 && decode_high(q, origin, e) > min {
        q -= 1;
    }
    while q < STEPS && decode_high(q + 1, origin, e) <= min {
        q += 1;
    }
    q
}

/// The step count whose decoded value is the least at least `max`.
fn quantize_max(max: f32, origin: f32, e: i8) -> u8 {
    let guess = ((f64::from(max) - f64::from(origin)) / f64::from(step(e))).ceil();
    let mut q = guess.clamp(0.0, f64::from(STEPS)) as u8;
    while q < STEPS && decode_low(q, origin, e) < max {
        q += 1;
    }
    while q > 0 && decode_low(q - 1, origin, e) >= max {
        q -= 1;
    }
    q
}

impl<K: QuantLanes> QuantNode<K> {
    /// The quantized form of `node`: the same handles and ranks, each
    /// occupied slot's box rounded outward to the node's steps.
    pub fn quantize(node: &WideNode<K>) -> Self {
        let bounds = node
            .slots()
            .fold(Aabb::EMPTY, |b, s| b.union(&node.slot_bounds(s)));
        let mut out = QuantNode {
            child: node.child,
            ranks: node.ranks,
            origin: [0.0; 3],
            exponent: [-126; 3],
            live: K::Live::try_from(0).ok().expect("0 fits every mask"),
            q: [[K::NO_BYTES; 3]; 2],
        };
        let mut live = 0u32;
        if bounds.is_empty() {
            return out;
        }
        for a in 0..3 {
            out.origin[a] = bounds.min[a];
            out.exponent[a] = axis_exponent(bounds.min[a], bounds.max[a]);
        }
        for slot in node.slots() {
            live |= 1 << slot;
            let b = node.slot_bounds(slot);
            for a in 0..3 {
                let (o, e) = (out.origin[a], out.exponent[a]);
                out.q[0][a].as_mut()[slot] = quantize_min(b.min[a], o, e);
                out.q[1][a].as_mut()[slot] = quantize_max(b.max[a], o, e);
            }
        }
        out.live = K::Live::try_from(live).ok().expect("a bit per slot");
        out
    }

    pub fn handle(&self, slot: usize) -> Handle {
        Handle(K::ids_lane(self.child, slot))
    }

    /// The occupied slots, in slot order.
    pub fn slots(&self) -> impl Iterator<Item = usize> + '_ {
        let live: u32 = self.live.into();
        (0..K::LANES).filter(move |&s| live >> s & 1 == 1)
    }

    /// The decoded box of `slot`, the larger of its fused and unfused
    /// decodings (empty for an empty slot).
    pub fn slot_bounds(&self, slot: usize) -> Aabb {
        let live: u32 = self.live.into();
        if live >> slot & 1 == 0 {
            return Aabb::EMPTY;
        }
        let p = |side: usize| {
            Vec3::from_array(std::array::from_fn(|a| {
                let q = self.q[side][a].as_ref()[slot];
                let (low, high) = decode_range(q, self.origin[a], self.exponent[a]);
                if side == 0 { low } else { high }
            }))
        };
        Aabb::new(p(0), p(1))
    }

    /// The entry distances of all slots along `ray` within `(tmin, tmax]`
    /// and the mask of the occupied ones it hits: the slab test of
    /// [`WideNode::intersect`] on the decoded boxes.
    #[inline(always)]
    pub fn intersect(&self, ray: &Ray, tmax: f32) -> (K, u32) {
        let origin = self.origin.map(K::splat);
        let step = self.exponent.map(|e| K::splat(step(e)));
        let (near, hits) = slab_test(
            |a, side| K::decode(&self.q[side][a], step[a], origin[a]),
            ray,
            tmax,
        );
        (near, hits & self.live.into())
    }
}

// The quantized node as a traversal layout: as the full node's, on the
// decoded boxes.
wide_node_layout!(QuantNode, QuantLanes);

/// What a quantized node may differ in from the full-precision node it
/// came from, checked: the same handles and ranks, every occupied slot's
/// decoded box containing the full box and tight to a step (one step
/// less outward would cut into it), and the same occupied slots.
pub fn check_quantized<K: QuantLanes>(full: &WideNode<K>, q: &QuantNode<K>) -> Result<(), String> {
    if (0..K::LANES).any(|s| full.handle(s) != q.handle(s)) {
        return Err("handles differ".into());
    }
    if full.ranks != q.ranks {
        return Err("ranks differ".into());
    }
    if !full.slots().eq(q.slots()) {
        return Err("occupied slots differ".into());
    }
    for s in full.slots() {
        let (b, d) = (full.slot_bounds(s), q.slot_bounds(s));
        for a in 0..3 {
            let (o, e) = (q.origin[a], q.exponent[a]);
            let (qmin, qmax) = (q.q[0][a].as_ref()[s], q.q[1][a].as_ref()[s]);
            if d.min[a] > b.min[a] || d.max[a] < b.max[a] {
                return Err(format!(
                    "slot {s} axis {a}: decoded {d:?} does not contain {b:?}"
                ));
            }
            if decode_high(qmin, o, e) > b.min[a] || decode_low(qmax, o, e) < b.max[a] {
                return Err(format!("slot {s} axis {a}: a decoding cuts into {b:?}"));
            }
            let looser_min = qmin < STEPS && decode_high(qmin + 1, o, e) <= b.min[a];
            let looser_max = qmax > 0 && decode_low(qmax - 1, o, e) >= b.max[a];
            if looser_min || looser_max {
                return Err(format!("slot {s} axis {a}: a step looser than it need be"));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Pcg32;

    /// A full node of the given occupied boxes (at most `K::LANES`).
    fn node<K: QuantLanes>(boxes: &[Aabb]) -> WideNode<K> {
        let mut n = WideNode::<K>::empty();
        for (slot, b) in boxes.iter().enumerate() {
            n.set(slot, b, Handle::leaf(slot, 1));
        }
        n
    }

    fn quantizes_conservatively<K: QuantLanes>(what: &str, boxes: &[Aabb]) {
        let full = node::<K>(boxes);
        let q = QuantNode::quantize(&full);
        check_quantized(&full, &q).unwrap_or_else(|e| panic!("{what}, {}-wide: {e}", K::LANES));
        for s in q.slots() {
            let d = q.slot_bounds(s);
            let b = boxes[s];
            assert!(
                d.min.cmple(b.min).all() && d.max.cmpge(b.max).all(),
                "{what}: slot {s} {d:?} does not contain {b:?}"
            );
        }
    }

    fn aabb(min: [f32; 3], max: [f32; 3]) -> Aabb {
        Aabb::new(Vec3::from(min), Vec3::from(max))
    }

    #[test]
    fn hard_boxes_quantize_to_containing_steps() {
        let cases: Vec<(&str, Vec<Aabb>)> = vec![
            (
                "flat on an axis",
                vec![
                    aabb([0.0, 1.0, 2.0], [1.0, 1.0, 3.0]),
                    aabb([0.5, 1.0, 2.0], [2.0, 1.0, 2.5]),
                ],
            ),
            ("one point", vec![aabb([3.0; 3], [3.0; 3])]),
            (
                "huge offsets",
                vec![
                    aabb([-3.0e38, -1.0, 1e30], [3.0e38, 1.0, 1e30]),
                    aabb([1e38, -3.3e38, 1e30], [3.3e38, 0.0, 2e30]),
                ],
            ),
            (
                "tiny box far out",
                vec![
                    aabb(
                        [1.0e4, 1.0e4, -1.0e4],
                        [1.0e4 + 1e-3, 1.0e4 + 2e-3, -1.0e4 + 1e-3],
                    ),
                    aabb([1.0e4, 1.0e4, -1.0e4], [1.0e4 + 1e-3, 1.0e4, -1.0e4]),
                ],
            ),
            (
                "subnormal extent",
                vec![aabb([0.0, -1e-40, 0.0], [1e-41, 1e-40, 5e-39])],
            ),
            (
                "signed zeros",
                vec![
                    aabb([-0.0, -0.0, 0.0], [0.0, 0.0, 1.0]),
                    aabb([-1.0, -0.0, -0.0], [-0.0, 1.0, 0.0]),
                ],
            ),
        ];
        for (what, boxes) in &cases {
            quantizes_conservatively::<f32x8>(what, boxes);
            quantizes_conservatively::<f32x16>(what, boxes);
        }
        let mut rng = Pcg32::new(3, 9);
        for _ in 0..500 {
            let scale = 10f32.powi(rng.next_f32().mul_add(20.0, -10.0) as i32);
            let centre =
                Vec3::from_array(std::array::from_fn(|_| rng.next_f32() - 0.5)) * scale * 1e3;
            let boxes: Vec<Aabb> = (0..16)
                .map(|_| {
                    let p = |rng: &mut Pcg32| {
                        centre + Vec3::from_array(std::array::from_fn(|_| rng.next_f32())) * scale
                    };
                    let (a, b) = (p(&mut rng), p(&mut rng));
                    Aabb::new(a.min(b), a.max(b))
                })
                .collect();
            quantizes_conservatively::<f32x8>("random", &boxes[..8]);
            quantizes_conservatively::<f32x16>("random", &boxes);
        }
    }

    /// A plane is at most one step, `2^e`, outside the exact one, and the
    /// step is at most twice the node's extent over 255.
    #[test]
    fn steps_are_tight_to_the_node() {
        let boxes = [
            aabb([0.0, 0.0, 0.0], [1.0, 0.25, 3.0]),
            aabb([0.3, 0.1, 1.0], [0.7, 0.2, 2.0]),
            aabb([0.5, 0.0, 2.9], [0.51, 0.01, 3.0]),
        ];
        let full = node::<f32x8>(&boxes);
        let q = QuantNode::quantize(&full);
        for a in 0..3 {
            let extent = [1.0f32, 0.25, 3.0][a];
            let step = step(q.exponent[a]);
            assert!(step <= 2.0 * extent / 255.0, "axis {a}: step {step}");
            for (s, b) in boxes.iter().enumerate() {
                let d = q.slot_bounds(s);
                assert!(b.min[a] - d.min[a] < step && d.max[a] - b.max[a] < step);
            }
        }
    }

    /// An empty slot is never entered, whatever its bytes, and the node's
    /// handles and ranks are kept.
    #[test]
    fn empty_slots_are_dead() {
        let full = node::<f32x8>(&[aabb([0.0; 3], [1.0; 3])]);
        let q = QuantNode::quantize(&full);
        assert_eq!(q.slots().collect::<Vec<_>>(), vec![0]);
        let ray = Ray::infinite(Vec3::new(0.5, 0.5, -1.0), Vec3::Z);
        let (_, hits) = q.intersect(&ray, f32::INFINITY);
        assert_eq!(hits, 1);
        let flat = Ray::infinite(Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, -0.0, 1.0));
        assert_eq!(q.intersect(&flat, f32::INFINITY).1 & !1, 0);
    }
}
