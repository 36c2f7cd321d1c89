//! Ray packets: structure-of-arrays chunks of `L::LANES` rays, and packets of
//! up to `CHUNKS` such chunks for large coherent packets.
//!
//! Every lane carries its own `tmax` (shrinking as it hits), best primitive
//! id and barycentrics, and a validity mask. Invalid rays (NaN or infinite
//! origin or direction, zero direction, empty interval) and padding lanes get
//! the empty interval `tmin = +inf, tmax = -inf`, so no box or primitive test
//! can accept them and they never disturb the other lanes.
//!
//! The packet also keeps what whole-packet tests need: whether all valid
//! lanes agree on each axis's direction sign, the order sign per axis, and
//! interval bounds of origins and reciprocal directions for the interval
//! arithmetic rejection of Wald, Boulos and Shirley 2007 ("Ray tracing
//! deformable scenes using dynamic bounding volume hierarchies", ACM TOG).

use crate::ray::{NO_HIT, Ray};
use crate::scene::CameraBasis;
use crate::simd::{Lanes, Mask, V3};

/// The widest lane type supported.
pub const MAX_LANES: usize = 16;

/// A ray list in structure-of-arrays form: origin, direction and interval
/// columns, invalid rays replaced by inert padding (see [`RayChunk`]).
///
/// Packet kernels read their lanes from here with contiguous vector loads,
/// the way Embree's packet API receives its rays already in SoA form. It is
/// made once per ray list, before tracing (the report's kernel-only column
/// makes it outside the clock). Rays held as a `&[Ray]` need none: see
/// [`RayStream::of_rays`].
///
/// For an image (rays in row-major order, `image_width` given) the columns
/// are laid out tile by tile: bands of [`BAND_ROWS`] rows, each cut into
/// squares of [`BAND_ROWS`] × [`BAND_ROWS`] pixels, each square into blocks
/// of [`BLOCK`] × [`BLOCK`] pixels (row of blocks by row of blocks), and
/// each block column by column (the image's right and bottom edges clip
/// squares and blocks; the layout stays a bijection). A 16 × 16 tile is then
/// 256 consecutive rays, and a 4 × 4 block 16 (one 16-lane chunk; two 8-lane
/// or four 4-lane chunks): packets read their rays as a few sequential
/// streams with one vector load per column and chunk, and a chunk covers a
/// square of pixels, which a small box covers better than a strip.
#[derive(Clone, Debug, Default)]
pub struct RaySoA {
    /// ox, oy, oz, dx, dy, dz, tmin, tmax.
    cols: [Vec<f32>; 8],
    /// `Some(width)` for the band layout of an image.
    image_width: Option<usize>,
}

/// Side of the square pixel blocks of the image layout of [`RaySoA`].
pub const BLOCK: usize = 4;

/// Rows per band, and side of the squares, of the image layout of [`RaySoA`].
pub const BAND_ROWS: usize = 16;

/// Rows of an image traced as one unit (a parallel work item, and the span
/// whose hits packet traversal gathers in a scratch buffer before writing
/// them out row by row): a multiple of every packet tile height and of the
/// layout's band, so no unit cuts a tile.
pub const IMAGE_BAND_ROWS: usize = 16;
const _: () = assert!(
    IMAGE_BAND_ROWS.is_multiple_of(BAND_ROWS)
        && BAND_ROWS.is_multiple_of(BLOCK)
        && IMAGE_BAND_ROWS.is_multiple_of(tile_shape(256).1)
        && IMAGE_BAND_ROWS.is_multiple_of(tile_shape(64).1)
        && IMAGE_BAND_ROWS.is_multiple_of(tile_shape(16).1)
);

/// Position of ray `i` of a row-major image `width` wide with `height` rows in
/// the image layout of [`RaySoA`].
#[inline(always)]
fn band_position(i: usize, width: usize, height: usize) -> usize {
    band_position_xy(i % width, i / width, width, height)
}

/// [`band_position`] of pixel `(x, y)`.
#[inline(always)]
fn band_position_xy(x: usize, y: usize, width: usize, height: usize) -> usize {
    let (x0, y0) = (x / BAND_ROWS * BAND_ROWS, y / BAND_ROWS * BAND_ROWS);
    // The (clipped) square holding the pixel: `sw` × `sh`.
    let (sw, sh) = (BAND_ROWS.min(width - x0), BAND_ROWS.min(height - y0));
    let (lx, ly) = (x - x0, y - y0);
    let (bx, by) = (lx / BLOCK * BLOCK, ly / BLOCK * BLOCK);
    // The (clipped) block's height.
    let bh = BLOCK.min(sh - by);
    y0 * width + x0 * sh + by * sw + bx * bh + (lx - bx) * bh + (ly - by)
}

/// Padding values of an inert lane, per [`RaySoA`] column.
const PAD: [f32; 8] = [
    0.0,
    0.0,
    0.0,
    1.0,
    1.0,
    1.0,
    f32::INFINITY,
    f32::NEG_INFINITY,
];

impl RaySoA {
    /// The SoA form of `rays`; with `image_width`, of an image that wide (if
    /// the count is a multiple of it) in the band layout.
    pub fn new(rays: &[Ray], image_width: Option<usize>) -> Self {
        let n = rays.len();
        let image_width = image_width.filter(|&w| w > 0 && n.is_multiple_of(w));
        let mut cols: [Vec<f32>; 8] = std::array::from_fn(|_| vec![0.0; n]);
        for (i, r) in rays.iter().enumerate() {
            let p = match image_width {
                Some(w) => band_position(i, w, n / w),
                None => i,
            };
            let ok = r.validate().is_ok();
            let v = if ok {
                [
                    r.origin.x, r.origin.y, r.origin.z, r.dir.x, r.dir.y, r.dir.z, r.tmin, r.tmax,
                ]
            } else {
                PAD
            };
            for (c, x) in cols.iter_mut().zip(v) {
                c[p] = x;
            }
        }
        RaySoA { cols, image_width }
    }
}

/// A view of rays, with their SoA form when the caller made one: what
/// accelerators trace.
///
/// [`RayStream::new`] pairs rays with a [`RaySoA`] made beforehand; packets
/// then load their lanes from its columns and store hits at the rays' SoA
/// positions. [`RayStream::of_rays`] is the rays alone, as a caller holds
/// them: packets gather each chunk's lanes from the `Ray`s themselves and
/// every position is the ray's index, so nothing of the size of the ray list
/// is made.
#[derive(Clone, Copy, Debug)]
pub struct RayStream<'a> {
    pub rays: &'a [Ray],
    /// Empty for a stream of rays alone ([`RayStream::of_rays`]).
    cols: [&'a [f32]; 8],
    /// The SoA's image width (band layout), if any.
    pub image_width: Option<usize>,
    /// For an image: its height and `1 / width`, so that positions need no
    /// integer division (see [`RayStream::position`]).
    height: usize,
    inv_width: f64,
}

impl<'a> RayStream<'a> {
    /// The stream of `rays`, whose SoA form is `soa` (made from the same rays).
    pub fn new(rays: &'a [Ray], soa: &'a RaySoA) -> Self {
        assert_eq!(rays.len(), soa.cols[0].len(), "SoA made from these rays");
        RayStream {
            rays,
            cols: std::array::from_fn(|i| &soa.cols[i][..]),
            image_width: soa.image_width,
            height: soa.image_width.map_or(0, |w| rays.len() / w),
            inv_width: soa.image_width.map_or(0.0, |w| 1.0 / w as f64),
        }
    }

    /// The stream of `rays` alone, in the caller's layout: packets gather
    /// their lanes from the rays, and each ray's position is its index.
    pub fn of_rays(rays: &'a [Ray]) -> Self {
        RayStream {
            rays,
            cols: [&[]; 8],
            image_width: None,
            height: 0,
            inv_width: 0.0,
        }
    }

    /// Whether the stream has SoA columns ([`RayStream::new`]), rather than
    /// the rays alone ([`RayStream::of_rays`]).
    #[inline(always)]
    pub fn has_soa(&self) -> bool {
        !self.rays.is_empty() && !self.cols[0].is_empty()
    }

    /// Position of ray `i` in the SoA columns.
    #[inline(always)]
    pub fn position(&self, i: usize) -> usize {
        match self.image_width {
            Some(w) => {
                // `i / w` from the reciprocal, off by at most one (i < 2^52),
                // then corrected: one multiply instead of a division.
                let mut y = (i as f64 * self.inv_width) as usize;
                if y * w > i {
                    y -= 1;
                } else if (y + 1) * w <= i {
                    y += 1;
                }
                band_position_xy(i - y * w, y, w, self.height)
            }
            None => i,
        }
    }

    /// Position of pixel `(x, y)` of an image stream (ray `y · width + x`):
    /// [`RayStream::position`] without the division.
    #[inline(always)]
    pub(crate) fn image_position(&self, x: usize, y: usize, width: usize) -> usize {
        debug_assert_eq!(self.image_width, Some(width));
        band_position_xy(x, y, width, self.height)
    }

    /// Prefetches every column's values at positions `start..start + n`
    /// (clipped to the stream), one cache line at a time.
    #[inline(always)]
    pub(crate) fn prefetch_run(&self, start: usize, n: usize) {
        const PER_LINE: usize = 64 / size_of::<f32>();
        for col in &self.cols {
            let end = (start + n).min(col.len());
            for p in (start..end).step_by(PER_LINE) {
                crate::simd::prefetch(&col[p]);
            }
        }
    }

    pub fn len(&self) -> usize {
        self.rays.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rays.is_empty()
    }

    /// Rays `start..end`. For an image, both must be whole bands of
    /// [`BAND_ROWS`] rows (or the end), so the band layout stays valid.
    pub fn slice(&self, start: usize, end: usize) -> RayStream<'a> {
        if let Some(w) = self.image_width {
            assert!(
                start.is_multiple_of(w * BAND_ROWS)
                    && (end.is_multiple_of(w * BAND_ROWS) || end == self.len())
            );
        }
        RayStream {
            rays: &self.rays[start..end],
            cols: self.cols.map(|c| c.get(start..end).unwrap_or_default()),
            image_width: self.image_width,
            height: self.image_width.map_or(0, |w| (end - start) / w),
            inv_width: self.inv_width,
        }
    }
}

/// The SoA columns of the rays `ids` of `rays` (at most `L::LANES`): the
/// transpose into SoA form fused into a chunk's load, for streams of rays
/// alone ([`RayStream::of_rays`]). Lanes past `ids` and invalid rays become
/// inert padding, exactly as [`RaySoA::new`] makes them: the validity test
/// is [`Ray::validate`]'s, lane by lane (NaN fails every comparison, so a
/// NaN anywhere invalidates the ray).
#[inline(always)]
fn gather_rays<L: Lanes>(rays: &[Ray], ids: &[u32]) -> [L; 8] {
    // Each ray's columns are its first 8 values (`Ray` is laid out so), one
    // row each, transposed in registers.
    let col: [L; 8] =
        L::transpose_rows(|k| ids.get(k).map_or(PAD, |&i| rays[i as usize].soa_row()));
    let inf = L::splat(f32::INFINITY);
    let zero = L::splat(0.0);
    let finite = |x: L| x.abs().lt(inf);
    let mut ok = col[6].le(col[7]) & col[7].ge(zero);
    for x in &col[..6] {
        ok = ok & finite(*x);
    }
    ok = ok & !(col[3].eq(zero) & col[4].eq(zero) & col[5].eq(zero));
    if (!ok).none() {
        return col;
    }
    std::array::from_fn(|c| L::select(ok, col[c], L::splat(PAD[c])))
}

/// `L::LANES` rays in SoA form, with their running closest hits.
#[derive(Clone, Copy, Debug)]
pub struct RayChunk<L: Lanes> {
    pub origin: V3<L>,
    pub dir: V3<L>,
    pub inv_dir: V3<L>,
    pub tmin: L,
    /// Shrinks to the closest hit found so far.
    pub tmax: L,
    /// Lanes holding a valid ray.
    pub valid: L::Mask,
    /// Sign bit of `inv_dir` per axis.
    pub neg: [L::Mask; 3],
    /// Closest primitive so far ([`NO_HIT`]: none).
    pub prim: L::Ids,
    /// Its position in the accelerator's primitive order.
    pub slot: L::Ids,
    pub u: L,
    pub v: L,
}

impl<L: Lanes> RayChunk<L> {
    /// A chunk of the rays at `positions` in a stream's SoA columns (at most
    /// `L::LANES`; missing lanes are padding). The positions must strictly
    /// increase, as [`for_each_packet`] makes them. A contiguous run loads
    /// with one vector load per column; others are gathered lane by lane.
    #[inline(always)]
    pub fn load(stream: &RayStream, positions: &[u32]) -> Self {
        debug_assert!(positions.len() <= L::LANES && L::LANES <= MAX_LANES);
        debug_assert!(!stream.has_soa() || positions.is_sorted_by(|a, b| a < b));
        let n = positions.len();
        let first = positions.first().map_or(0, |&p| p as usize);
        // Strictly increasing positions with equal end points are one
        // contiguous run.
        let contiguous = n == L::LANES && positions[n - 1] as usize == first + n - 1;
        let col: [L; 8] = if !stream.has_soa() {
            gather_rays(stream.rays, positions)
        } else if contiguous {
            std::array::from_fn(|c| L::load(&stream.cols[c][first..first + n]))
        } else {
            let mut buf = [[0.0f32; MAX_LANES]; 8];
            for (c, row) in buf.iter_mut().enumerate() {
                row.fill(PAD[c]);
            }
            for (k, &p) in positions.iter().enumerate() {
                for (c, row) in buf.iter_mut().enumerate() {
                    row[k] = stream.cols[c][p as usize];
                }
            }
            std::array::from_fn(|c| L::load(&buf[c]))
        };
        Self::from_columns(col)
    }

    /// The primary rays of `camera` through the pixels `(x, y)` (at most
    /// `L::LANES`; missing lanes are padding) of the rows from `first_row`
    /// on (`y` counted from `first_row`), made in registers: the arithmetic
    /// of [`CameraBasis::ray`], lane by lane in the same order, so each lane
    /// is that ray bit for bit.
    #[inline(always)]
    pub fn primary(camera: &CameraBasis, first_row: u32, pixels: &[(u32, u32)]) -> Self {
        debug_assert!(pixels.len() <= L::LANES && L::LANES <= MAX_LANES);
        let ids = pixels;
        let xs = L::from_fn(|k| ids.get(k).map_or(0.0, |&(x, _)| x as f32));
        let ys = L::from_fn(|k| ids.get(k).map_or(0.0, |&(_, y)| (first_row + y) as f32));
        let (w, h) = (camera.width as f32, camera.height as f32);
        let (sw, sh, half) = (L::splat(w), L::splat(h), L::splat(0.5));
        let (one, two) = (L::splat(1.0), L::splat(2.0));
        let u = ((xs + half) / sw * two - one) * L::splat(camera.h) * L::splat(w / h);
        let v = (one - (ys + half) / sh * two) * L::splat(camera.h);
        let axis = |f: f32, r: f32, up: f32| L::splat(f) + u * L::splat(r) + v * L::splat(up);
        let (f, r, up) = (camera.forward, camera.right, camera.up_cam);
        let d = [
            axis(f.x, r.x, up.x),
            axis(f.y, r.y, up.y),
            axis(f.z, r.z, up.z),
        ];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let e = camera.eye;
        let valid = L::mask_from_bits(((1u64 << ids.len()) - 1) as u32);
        let col = [
            L::splat(e.x),
            L::splat(e.y),
            L::splat(e.z),
            d[0] / len,
            d[1] / len,
            d[2] / len,
            L::select(valid, L::splat(0.0), L::splat(PAD[6])),
            L::select(valid, L::splat(f32::INFINITY), L::splat(PAD[7])),
        ];
        Self::from_columns(col)
    }

    /// A chunk of rays from their SoA columns (origin, direction, `tmin`,
    /// `tmax`; invalid lanes already padding), with their per-ray constants
    /// and no hit yet.
    #[inline(always)]
    fn from_columns(col: [L; 8]) -> Self {
        // A valid ray has `tmin <= tmax` (`Ray::validate`); invalid rays and
        // padding hold the empty interval `+inf > -inf`.
        let valid = col[6].le(col[7]);
        let dir = V3::new(col[3], col[4], col[5]);
        // The same IEEE division as `Ray::new`'s `recip`: bit-identical.
        let one = L::splat(1.0);
        let inv_dir = V3::new(one / dir.x, one / dir.y, one / dir.z);
        RayChunk {
            origin: V3::new(col[0], col[1], col[2]),
            dir,
            inv_dir,
            tmin: col[6],
            tmax: col[7],
            valid,
            neg: [
                inv_dir.x.sign_negative(),
                inv_dir.y.sign_negative(),
                inv_dir.z.sign_negative(),
            ],
            prim: L::ids_splat(NO_HIT),
            slot: L::ids_splat(u32::MAX),
            u: L::splat(0.0),
            v: L::splat(0.0),
        }
    }

    /// The lanes whose `[tmin, tmax]` overlaps the box of `planes`: the
    /// Williams et al. slab test per lane, planes chosen by each lane's sign
    /// bits (or once per box, in [`BoxPlanes::new`], when the packet's lanes
    /// share their signs), far distance padded by `1 + 2γ(3)` (Ize 2013)
    /// exactly as the scalar test.
    ///
    /// `finite_inv` (no lane has a zero direction component, so no plane
    /// distance can be `0 · ∞ = NaN`) selects the one-instruction min/max;
    /// with no NaN about, both give the same values.
    #[inline(always)]
    pub fn box_mask(&self, planes: &BoxPlanes<L>, finite_inv: bool) -> L::Mask {
        let slab = |a: usize| -> (L, L) {
            let (lo, hi) = (planes.near[a], planes.far[a]);
            if planes.ordered {
                (lo, hi)
            } else {
                (
                    L::select(self.neg[a], hi, lo),
                    L::select(self.neg[a], lo, hi),
                )
            }
        };
        let o = &self.origin;
        let inv = &self.inv_dir;
        let (x0, x1) = slab(0);
        let (y0, y1) = slab(1);
        let (z0, z1) = slab(2);
        let tx0 = (x0 - o.x) * inv.x;
        let tx1 = (x1 - o.x) * inv.x;
        let ty0 = (y0 - o.y) * inv.y;
        let ty1 = (y1 - o.y) * inv.y;
        let tz0 = (z0 - o.z) * inv.z;
        let tz1 = (z1 - o.z) * inv.z;
        let scale = L::splat(crate::aabb::FAR_SCALE);
        if finite_inv {
            let near = tx0.fast_max(ty0).fast_max(tz0).fast_max(self.tmin);
            let far = tx1.fast_min(ty1).fast_min(tz1).fast_min(self.tmax) * scale;
            return near.le(far);
        }
        // Same operand order as the scalar test: NaN plane distances drop out.
        let near = L::splat(f32::NEG_INFINITY).max(tx0).max(ty0).max(tz0);
        let far = L::splat(f32::INFINITY).min(tx1).min(ty1).min(tz1);
        let t0 = near.max(self.tmin);
        let t1 = far.min(self.tmax) * scale;
        t0.le(t1)
    }
}

/// A box's slab planes broadcast to lanes, made once per node and shared by
/// every chunk tested against it. When the packet's lanes share their
/// direction signs the near and far plane of each axis are chosen here, as
/// the Williams et al. test does with the ray's sign bits; otherwise each
/// chunk picks them per lane.
#[derive(Clone, Copy, Debug)]
pub struct BoxPlanes<L> {
    /// Per axis: the near and far plane (`ordered`), else `min` and `max`.
    near: [L; 3],
    far: [L; 3],
    ordered: bool,
}

impl<L: Lanes> BoxPlanes<L> {
    /// The planes of the box `min`–`max`; `uniform_neg`: the packet's shared
    /// direction signs ([`PacketInfo::uniform_neg`]).
    #[inline(always)]
    pub fn new(min: [f32; 3], max: [f32; 3], uniform_neg: Option<[bool; 3]>) -> Self {
        match uniform_neg {
            Some(neg) => {
                let pick =
                    |a: usize, near: bool| L::splat(if neg[a] == near { max[a] } else { min[a] });
                BoxPlanes {
                    near: std::array::from_fn(|a| pick(a, true)),
                    far: std::array::from_fn(|a| pick(a, false)),
                    ordered: true,
                }
            }
            None => BoxPlanes {
                near: min.map(L::splat),
                far: max.map(L::splat),
                ordered: false,
            },
        }
    }
}

/// Whole-packet data for the packet tests.
#[derive(Clone, Copy, Debug)]
pub struct PacketInfo {
    /// `Some(signs)` when all valid lanes agree on all three direction signs.
    pub uniform_neg: Option<[bool; 3]>,
    /// The sign used to order children per axis: the shared sign when the
    /// lanes agree; otherwise the sign of the sum of the lanes' direction
    /// components on that axis (the majority by magnitude).
    pub order_neg: [bool; 3],
    /// Interval bounds for the whole-packet rejection, per axis; used only on
    /// the axes of `ia_axis`, where the reciprocal directions are all finite
    /// and of one sign.
    pub origin_lo: [f32; 3],
    pub origin_hi: [f32; 3],
    pub inv_lo: [f32; 3],
    pub inv_hi: [f32; 3],
    pub ia_axis: [bool; 3],
    /// Smallest tmin and largest initial tmax over valid lanes.
    pub tmin_lo: f32,
    pub tmax_hi: f32,
    /// Number of valid rays.
    pub valid: usize,
    /// Every valid lane's reciprocal direction is finite (no zero direction
    /// component), so box tests cannot meet `0 · ∞` and may use the
    /// NaN-oblivious min/max.
    pub finite_inv: bool,
}

impl PacketInfo {
    pub fn of<L: Lanes>(chunks: &[RayChunk<L>]) -> Self {
        let inf = L::splat(f32::INFINITY);
        let ninf = L::splat(f32::NEG_INFINITY);
        let zero = L::splat(0.0);
        let mut lo = [inf; 3];
        let mut hi = [ninf; 3];
        let mut ilo = [inf; 3];
        let mut ihi = [ninf; 3];
        // Per axis, lane by lane over the chunks: some valid lane negative,
        // every valid lane negative, every valid reciprocal finite. Kept as
        // masks and read once at the end.
        let mut some_neg = [L::mask_splat(false); 3];
        let mut all_neg = [L::mask_splat(true); 3];
        let mut finite = [L::mask_splat(true); 3];
        let mut tmin_lo = inf;
        let mut tmax_hi = ninf;
        let mut valid = 0u32;
        for c in chunks {
            let m = c.valid;
            valid += m.bits().count_ones();
            let o = [c.origin.x, c.origin.y, c.origin.z];
            let inv = [c.inv_dir.x, c.inv_dir.y, c.inv_dir.z];
            if (!m).none() {
                // Every lane valid (a whole tile's chunk): the same values
                // without the selects.
                for a in 0..3 {
                    lo[a] = lo[a].min(o[a]);
                    hi[a] = hi[a].max(o[a]);
                    ilo[a] = ilo[a].min(inv[a]);
                    ihi[a] = ihi[a].max(inv[a]);
                    some_neg[a] = some_neg[a] | c.neg[a];
                    all_neg[a] = all_neg[a] & c.neg[a];
                    finite[a] = finite[a] & inv[a].abs().lt(inf);
                }
                tmin_lo = tmin_lo.min(c.tmin);
                tmax_hi = tmax_hi.max(c.tmax);
                continue;
            }
            for a in 0..3 {
                lo[a] = lo[a].min(L::select(m, o[a], inf));
                hi[a] = hi[a].max(L::select(m, o[a], ninf));
                ilo[a] = ilo[a].min(L::select(m, inv[a], inf));
                ihi[a] = ihi[a].max(L::select(m, inv[a], ninf));
                some_neg[a] = some_neg[a] | (c.neg[a] & m);
                all_neg[a] = all_neg[a] & (c.neg[a] | !m);
                finite[a] = finite[a] & (inv[a].abs().lt(inf) | !m);
            }
            tmin_lo = tmin_lo.min(L::select(m, c.tmin, inf));
            tmax_hi = tmax_hi.max(L::select(m, c.tmax, ninf));
        }
        let valid = valid as usize;
        let every = |m: L::Mask| (!m).none();
        let agree = |a: usize| some_neg[a].none() || every(all_neg[a]);
        let finite = finite.map(every);
        let uniform_neg =
            (valid > 0 && (0..3).all(agree)).then(|| std::array::from_fn(|a| some_neg[a].any()));
        // Only where the lanes disagree: the sign of the summed directions.
        let summed_negative = |a: usize| {
            let sum = chunks.iter().fold(zero, |sum, c| {
                sum + L::select(c.valid, [c.dir.x, c.dir.y, c.dir.z][a], zero)
            });
            sum.reduce_add() < 0.0
        };
        let order_neg = std::array::from_fn(|a| {
            if agree(a) {
                some_neg[a].any()
            } else {
                summed_negative(a)
            }
        });
        PacketInfo {
            uniform_neg,
            order_neg,
            origin_lo: lo.map(L::reduce_min),
            origin_hi: hi.map(L::reduce_max),
            inv_lo: ilo.map(L::reduce_min),
            inv_hi: ihi.map(L::reduce_max),
            ia_axis: std::array::from_fn(|a| finite[a] && agree(a) && valid > 0),
            tmin_lo: tmin_lo.reduce_min(),
            tmax_hi: tmax_hi.reduce_max(),
            valid,
            finite_inv: finite.iter().all(|&f| f),
        }
    }

    /// Interval-arithmetic rejection: `true` only when no ray of the packet
    /// can hit the box. Each axis's entry and exit distance is bounded below
    /// and above by the four corner products of the origin and reciprocal
    /// intervals; the bounds are widened by 1e-6 relative (far more than the
    /// f32 rounding of one subtraction and one multiplication), so the test
    /// never rejects a box that a ray hits.
    #[inline]
    pub fn rejects(&self, min: [f32; 3], max: [f32; 3]) -> bool {
        if self.valid == 0 {
            return true;
        }
        let mut near_lo = self.tmin_lo;
        let mut far_hi = self.tmax_hi;
        for a in 0..3 {
            if !self.ia_axis[a] {
                continue;
            }
            // Entry plane: min for positive directions, max for negative.
            let neg = self.inv_lo[a] < 0.0;
            let (pe, px) = if neg {
                (max[a], min[a])
            } else {
                (min[a], max[a])
            };
            let bounds = |plane: f32| {
                let (d0, d1) = (plane - self.origin_hi[a], plane - self.origin_lo[a]);
                let c = [
                    d0 * self.inv_lo[a],
                    d0 * self.inv_hi[a],
                    d1 * self.inv_lo[a],
                    d1 * self.inv_hi[a],
                ];
                (
                    c.iter().copied().fold(f32::INFINITY, f32::min),
                    c.iter().copied().fold(f32::NEG_INFINITY, f32::max),
                )
            };
            let (enter_lo, _) = bounds(pe);
            let (_, exit_hi) = bounds(px);
            near_lo = near_lo.max(enter_lo - 1e-6 * enter_lo.abs());
            far_hi = far_hi.min(exit_hi + 1e-6 * exit_hi.abs());
        }
        near_lo > far_hi
    }
}

/// Image tile sizes `(width, height)` for a packet of `rays` rays, so that a
/// packet of primary rays covers a compact block of pixels made of whole
/// [`BLOCK`]-row block columns of the image layout.
pub const fn tile_shape(rays: usize) -> (usize, usize) {
    match rays {
        256 => (16, 16),
        64 => (8, 8),
        16 => (4, 4),
        8 => (2, 4),
        4 => (1, 4),
        n => (1, n),
    }
}

/// Calls `f` with the ray indices of each packet of at most `size` rays of
/// `stream`, and beside them the rays' positions in the stream's SoA columns
/// (the same order), so that loads and stores need not map indices to
/// positions ray by ray.
///
/// - `image_width: Some(w)` (rays are an image in row-major order): tiles of
///   [`tile_shape`], lanes in [`RaySoA`] position order within the tile
///   (block by block, column by column). On a stream laid out as this
///   image, every chunk of a whole tile is then a contiguous run of the
///   layout and covers a square or a column of pixels, and a whole tile's
///   positions are one run per row of blocks, so they cost no per-ray
///   arithmetic; on any other stream a tile's rays are sorted by position;
/// - `None`: any ray list, grouped by direction octant (a stable counting
///   sort) so that lanes agree on signs, then cut into consecutive packets
///   (sorted by position within a packet when the stream has an image
///   layout).
///
/// Within a packet the positions strictly increase, as [`RayChunk::load`]
/// requires.
pub fn for_each_packet(
    stream: &RayStream,
    size: usize,
    image_width: Option<usize>,
    mut f: impl FnMut(&[u32], &[u32]),
) {
    let rays = stream.rays;
    let size = size.max(1);
    if let Some(w) = image_width.filter(|&w| w > 0 && rays.len().is_multiple_of(w))
        && !stream.has_soa()
    {
        // Rays alone: positions are indices, in any order.
        let (tw, _) = tile_shape(size);
        for_each_tile(w, rays.len() / w, size, |ids, (_, ty), (x1, y1)| {
            // The rays of the tile to the right, the next one or close to it:
            // a tile's rows are far apart in the caller's row-major list,
            // too many streams for the hardware prefetcher alone.
            prefetch_rows(rays, w, (x1, ty), ((x1 + tw).min(w), y1));
            f(ids, ids)
        });
        return;
    }
    // The grouping's buffers are the thread's, reused from call to call, so
    // tracing allocates nothing per call (taken out of the thread-local
    // while in use, so a nested call would only allocate its own).
    let mut scratch = PACKET_SCRATCH.take();
    let PacketScratch {
        positions,
        pairs,
        ids,
        pattern,
        order,
    } = &mut scratch;
    match image_width {
        Some(w) if w > 0 && rays.len().is_multiple_of(w) => {
            let h = rays.len() / w;
            let (tw, th) = tile_shape(size);
            // Tiles that nest in the layout's squares and blocks are already in
            // its order when taken block by block, column by column.
            let nests = |t: usize| {
                BAND_ROWS.is_multiple_of(t) && (BLOCK.is_multiple_of(t) || t.is_multiple_of(BLOCK))
            };
            let nested = nests(tw) && nests(th);
            // The stream is laid out as this very image.
            let laid_out = stream.image_width == Some(w);
            // The ray offsets of a whole tile from its corner pixel, in the
            // order below: whole tiles are this pattern plus a base index.
            pattern.clear();
            push_tile_ids(pattern, w, (0, 0), (tw, th));
            let tile = |tx: usize, ty: usize| {
                ids.clear();
                let (x1, y1) = ((tx + tw).min(w), (ty + th).min(h));
                let whole = x1 - tx == tw && y1 - ty == th;
                if nested && laid_out && whole {
                    let base = (ty * w + tx) as u32;
                    ids.extend(pattern.iter().map(|&o| base + o));
                    // Each row of blocks of a whole nested tile is one run of
                    // the layout, starting at the tile's left column.
                    positions.clear();
                    for by in (ty..y1).step_by(BLOCK) {
                        let start = band_position_xy(tx, by, w, h) as u32;
                        positions.extend(start..start + (tw * BLOCK.min(th)) as u32);
                    }
                    debug_assert!(
                        ids.iter()
                            .zip(positions.iter())
                            .all(|(&i, &p)| stream.position(i as usize) == p as usize)
                    );
                    f(ids, positions);
                    return;
                }
                push_tile_ids(ids, w, (tx, ty), (x1, y1));
                in_position_order(stream, ids, positions, pairs);
                f(ids, positions);
            };
            // Square by square when nested, so that packets read the layout
            // in order.
            for_each_tile_corner(w, h, (tw, th), nested, tile);
        }
        _ => {
            let mut counts = [0usize; 9];
            for r in rays {
                counts[r.octant() + 1] += 1;
            }
            for o in 0..8 {
                counts[o + 1] += counts[o];
            }
            let starts = counts;
            let mut next = counts;
            order.clear();
            order.resize(rays.len(), 0);
            for (i, r) in rays.iter().enumerate() {
                let o = r.octant();
                order[next[o]] = i as u32;
                next[o] += 1;
            }
            for o in 0..8 {
                for packet in order[starts[o]..starts[o + 1]].chunks(size) {
                    if stream.image_width.is_none() {
                        // Positions are indices, increasing within an octant.
                        f(packet, packet);
                    } else {
                        ids.clear();
                        ids.extend_from_slice(packet);
                        in_position_order(stream, ids, positions, pairs);
                        f(ids, positions);
                    }
                }
            }
        }
    }
    PACKET_SCRATCH.set(scratch);
}

/// Prefetches the entries of the pixels `from..to` (corners, exclusive end)
/// of a row-major image `width` wide (its rays, or its hits).
#[inline(always)]
pub(crate) fn prefetch_rows<T>(
    items: &[T],
    width: usize,
    from: (usize, usize),
    to: (usize, usize),
) {
    if from.0 < to.0 {
        for y in from.1..to.1 {
            crate::simd::prefetch_slice(&items[y * width + from.0..y * width + to.0]);
        }
    }
}

/// Calls `f` with the pixel ids (`y · width + x`) of each tile of
/// [`tile_shape`]`(size)` of an image `width` × `height`, with the tile's
/// corners (exclusive end, clipped at the image's edges): the packets of
/// [`for_each_packet`] for an image of rays alone, square by square when the
/// tiles nest in [`BAND_ROWS`] squares, ids block by block, each block
/// column by column.
pub fn for_each_tile(
    width: usize,
    height: usize,
    size: usize,
    mut f: impl FnMut(&[u32], (usize, usize), (usize, usize)),
) {
    for_each_tile_pixels(width, height, size, false, |ids, _, from, to| {
        f(ids, from, to)
    })
}

/// [`for_each_tile`], also handing over each id's pixel `(x, y)` (in the
/// same order) when `pixels` is set, so that rays made from pixel
/// coordinates need no division.
pub(crate) fn for_each_tile_pixels(
    width: usize,
    height: usize,
    size: usize,
    pixels: bool,
    mut f: impl FnMut(&[u32], &[(u32, u32)], (usize, usize), (usize, usize)),
) {
    let (w, h) = (width, height);
    let (tw, th) = tile_shape(size.max(1));
    let mut scratch = PACKET_SCRATCH.take();
    let PacketScratch {
        ids,
        pattern,
        pairs: xy,
        ..
    } = &mut scratch;
    pattern.clear();
    push_tile_ids(pattern, w, (0, 0), (tw, th));
    let tile = |tx: usize, ty: usize| {
        ids.clear();
        let (x1, y1) = ((tx + tw).min(w), (ty + th).min(h));
        if x1 - tx == tw && y1 - ty == th {
            let base = (ty * w + tx) as u32;
            ids.extend(pattern.iter().map(|&o| base + o));
        } else {
            push_tile_ids(ids, w, (tx, ty), (x1, y1));
        }
        xy.clear();
        if pixels {
            // The order of `push_tile_ids`: blocks row by row, each column
            // by column.
            for by in (ty..y1).step_by(BLOCK) {
                for bx in (tx..x1).step_by(BLOCK) {
                    for x in bx..(bx + BLOCK).min(x1) {
                        xy.extend((by..(by + BLOCK).min(y1)).map(|y| (x as u32, y as u32)));
                    }
                }
            }
            debug_assert!(
                ids.iter()
                    .zip(xy.iter())
                    .all(|(&i, &(x, y))| i as usize == y as usize * w + x as usize)
            );
        }
        f(ids, xy, (tx, ty), (x1, y1));
    };
    let nested = BAND_ROWS.is_multiple_of(tw) && BAND_ROWS.is_multiple_of(th);
    for_each_tile_corner(w, h, (tw, th), nested, tile);
    PACKET_SCRATCH.set(scratch);
}

/// Calls `tile(tx, ty)` with the corner of every tile of `shape` of an image
/// `w` × `h`: square by square of [`BAND_ROWS`] × [`BAND_ROWS`] pixels when
/// the tiles nest in those squares, else row of tiles by row of tiles.
fn for_each_tile_corner(
    w: usize,
    h: usize,
    (tw, th): (usize, usize),
    nested: bool,
    mut tile: impl FnMut(usize, usize),
) {
    if nested {
        for y0 in (0..h).step_by(BAND_ROWS) {
            for x0 in (0..w).step_by(BAND_ROWS) {
                for ty in (y0..(y0 + BAND_ROWS).min(h)).step_by(th) {
                    for tx in (x0..(x0 + BAND_ROWS).min(w)).step_by(tw) {
                        tile(tx, ty);
                    }
                }
            }
        }
    } else {
        for ty in (0..h).step_by(th) {
            for tx in (0..w).step_by(tw) {
                tile(tx, ty);
            }
        }
    }
}

/// [`for_each_packet`]'s buffers.
#[derive(Default)]
struct PacketScratch {
    positions: Vec<u32>,
    pairs: Vec<(u32, u32)>,
    ids: Vec<u32>,
    pattern: Vec<u32>,
    order: Vec<u32>,
}

thread_local! {
    static PACKET_SCRATCH: std::cell::Cell<PacketScratch> = std::cell::Cell::default();
}

/// Sorts a packet's ray indices by their positions in `stream`, and writes
/// those positions to `positions` in the same order (`pairs` is scratch).
fn in_position_order(
    stream: &RayStream,
    ids: &mut [u32],
    positions: &mut Vec<u32>,
    pairs: &mut Vec<(u32, u32)>,
) {
    positions.clear();
    positions.extend(ids.iter().map(|&i| stream.position(i as usize) as u32));
    if !positions.is_sorted() {
        pairs.clear();
        pairs.extend(positions.iter().copied().zip(ids.iter().copied()));
        pairs.sort_unstable();
        for (&(p, i), (pos, id)) in pairs.iter().zip(positions.iter_mut().zip(ids.iter_mut())) {
            (*pos, *id) = (p, i);
        }
    }
}

/// Appends the ray indices of the pixels `from..to` (corners, exclusive
/// end) of an image `width` wide in the layout's order: blocks row by row,
/// each column by column.
fn push_tile_ids(ids: &mut Vec<u32>, width: usize, from: (usize, usize), to: (usize, usize)) {
    let ((tx, ty), (x1, y1)) = (from, to);
    for by in (ty..y1).step_by(BLOCK) {
        for bx in (tx..x1).step_by(BLOCK) {
            for x in bx..(bx + BLOCK).min(x1) {
                ids.extend((by..(by + BLOCK).min(y1)).map(|y| (y * width + x) as u32));
            }
        }
    }
}

/// A stream's packets as [`for_each_packet`] makes them, collected.
#[derive(Clone, Debug, Default)]
pub struct PacketGroups {
    /// Ray indices in packet order.
    pub order: Vec<u32>,
    /// The rays' SoA positions, in the same order.
    pub positions: Vec<u32>,
    /// Each packet's `(start, len)` in that order.
    pub groups: Vec<(u32, u32)>,
}

/// [`for_each_packet`]'s packets collected.
pub fn group_rays(stream: &RayStream, size: usize, image_width: Option<usize>) -> PacketGroups {
    let n = stream.rays.len();
    let mut out = PacketGroups {
        order: Vec::with_capacity(n),
        positions: Vec::with_capacity(n),
        groups: Vec::with_capacity(n.div_ceil(size.max(1))),
    };
    for_each_packet(stream, size, image_width, |ids, positions| {
        out.groups.push((out.order.len() as u32, ids.len() as u32));
        out.order.extend_from_slice(ids);
        out.positions.extend_from_slice(positions);
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn camera_lanes_are_the_camera_rays_bit_for_bit() {
        use crate::scene::Camera;
        use wide::{f32x4, f32x8, f32x16};
        let cam = Camera::new(Vec3::new(0.3, 1.7, -4.0), Vec3::new(-0.2, 0.9, 1.0), 61.0);
        let basis = cam.basis(37, 23);
        let bits = |v: Vec3| v.to_array().map(f32::to_bits);
        fn check<L: Lanes>(basis: &CameraBasis, first_row: u32, bits: impl Fn(Vec3) -> [u32; 3]) {
            let rows = basis.height - first_row;
            let ids: Vec<(u32, u32)> = (0..basis.width * rows)
                .map(|i| (i % basis.width, i / basis.width))
                .collect();
            for lane_ids in ids.chunks(L::LANES) {
                let c = RayChunk::<L>::primary(basis, first_row, lane_ids);
                assert_eq!(c.valid.bits().count_ones() as usize, lane_ids.len());
                for (k, &(x, y)) in lane_ids.iter().enumerate() {
                    let (i, r) = ((x, y), basis.ray(x, first_row + y));
                    let lane = |v: &V3<L>| Vec3::new(v.x.lane(k), v.y.lane(k), v.z.lane(k));
                    assert_eq!(bits(lane(&c.origin)), bits(r.origin), "ray {i:?}");
                    assert_eq!(bits(lane(&c.dir)), bits(r.dir), "ray {i:?}");
                    assert_eq!(bits(lane(&c.inv_dir)), bits(r.inv_dir), "ray {i:?}");
                    assert_eq!((c.tmin.lane(k), c.tmax.lane(k)), (r.tmin, r.tmax));
                }
            }
        }
        for first_row in [0, 7] {
            check::<f32>(&basis, first_row, bits);
            check::<f32x4>(&basis, first_row, bits);
            check::<f32x8>(&basis, first_row, bits);
            check::<f32x16>(&basis, first_row, bits);
        }
    }

    #[test]
    fn gathered_lanes_are_the_soa_lanes_bit_for_bit() {
        use wide::f32x16;
        // Valid rays, and invalid ones of every kind, which both forms pad.
        let mut rays: Vec<Ray> = (0..61)
            .map(|i| {
                let f = i as f32;
                Ray::new(
                    Vec3::new(f, -f * 0.5, 2.0),
                    Vec3::new(1.0 - f * 0.03, -0.0, f * 0.1 - 2.0),
                    f * 0.01,
                    100.0 + f,
                )
            })
            .collect();
        rays[3].origin.x = f32::NAN;
        rays[8].dir = Vec3::ZERO;
        rays[9].dir.y = f32::INFINITY;
        rays[15].tmin = 5.0;
        rays[15].tmax = 1.0;
        rays[20].tmax = f32::NAN;
        rays[33].tmax = -1.0;
        rays[40].origin.z = f32::NEG_INFINITY;
        let soa = RaySoA::new(&rays, None);
        let stream = RayStream::new(&rays, &soa);
        let held = RayStream::of_rays(&rays);
        let ids: Vec<u32> = (0..rays.len() as u32).collect();
        for lane_ids in ids.chunks(16) {
            let a = RayChunk::<f32x16>::load(&stream, lane_ids);
            let b = RayChunk::<f32x16>::load(&held, lane_ids);
            assert_eq!(a.valid.bits(), b.valid.bits(), "{lane_ids:?}");
            let cols = |c: &RayChunk<f32x16>| {
                [
                    c.origin.x, c.origin.y, c.origin.z, c.dir.x, c.dir.y, c.dir.z, c.tmin, c.tmax,
                ]
                .map(|v| v.to_array().map(f32::to_bits))
            };
            assert_eq!(cols(&a), cols(&b), "{lane_ids:?}");
        }
    }

    #[test]
    fn image_layout_is_a_bijection_and_packets_follow_it() {
        for (w, h) in [(1, 1), (3, 5), (16, 16), (17, 33), (100, 37), (64, 48)] {
            let n = w * h;
            let mut seen = vec![false; n];
            for i in 0..n {
                let p = band_position(i, w, h);
                assert!(p < n && !seen[p], "{w}x{h}: pixel {i} at {p}");
                seen[p] = true;
            }
            // Directions in every octant, so octant packets span the layout.
            let sign = |k: usize| if k.is_multiple_of(2) { 1.0 } else { -1.0 };
            let rays: Vec<Ray> = (0..n)
                .map(|i| {
                    Ray::new(
                        Vec3::ZERO,
                        Vec3::new(sign(i), sign(i / 3), sign(i / 7)),
                        0.0,
                        1.0,
                    )
                })
                .collect();
            let laid_out = RaySoA::new(&rays, Some(w));
            let plain = RaySoA::new(&rays, None);
            // Tiles over the image layout, tiles over a plain stream, and
            // octant groups over the image layout.
            let cases = [(&laid_out, Some(w)), (&plain, Some(w)), (&laid_out, None)];
            for ((soa, tiles), size) in cases
                .into_iter()
                .flat_map(|c| [1, 2, 4, 8, 16, 64, 256, 7, 32].map(|s| (c, s)))
            {
                let stream = RayStream::new(&rays, soa);
                let mut count = 0;
                let mut traced = vec![false; n];
                for_each_packet(&stream, size, tiles, |ids, positions| {
                    assert!(!ids.is_empty() && ids.len() <= size);
                    for &i in ids {
                        assert!(!traced[i as usize], "{w}x{h} size {size}: ray {i} twice");
                        traced[i as usize] = true;
                    }
                    let pos: Vec<u32> = ids
                        .iter()
                        .map(|&i| stream.position(i as usize) as u32)
                        .collect();
                    assert_eq!(positions, pos, "{w}x{h} size {size} tiles {tiles:?}");
                    assert!(
                        pos.windows(2).all(|p| p[0] < p[1]),
                        "{w}x{h} size {size}: {pos:?}"
                    );
                    count += ids.len();
                });
                assert_eq!(count, n);
            }
            let soa = RaySoA::new(&rays, Some(w));
            let stream = RayStream::new(&rays, &soa);
            for i in 0..n {
                assert_eq!(stream.position(i), band_position(i, w, h), "{w}x{h}: {i}");
            }
        }
    }

    /// `PacketInfo::of` as it was first written (per-chunk popcounts and an
    /// unconditional direction sum): the oracle for the mask form.
    fn reference_info<L: Lanes>(chunks: &[RayChunk<L>]) -> PacketInfo {
        let inf = L::splat(f32::INFINITY);
        let ninf = L::splat(f32::NEG_INFINITY);
        let zero = L::splat(0.0);
        let mut lo = [inf; 3];
        let mut hi = [ninf; 3];
        let mut ilo = [inf; 3];
        let mut ihi = [ninf; 3];
        let mut sum = [zero; 3];
        let mut negs = [0u32; 3];
        let mut finite = [true; 3];
        let mut tmin_lo = inf;
        let mut tmax_hi = ninf;
        let mut valid = 0u32;
        for c in chunks {
            let m = c.valid;
            valid += m.bits().count_ones();
            let o = [c.origin.x, c.origin.y, c.origin.z];
            let d = [c.dir.x, c.dir.y, c.dir.z];
            let inv = [c.inv_dir.x, c.inv_dir.y, c.inv_dir.z];
            for a in 0..3 {
                lo[a] = lo[a].min(L::select(m, o[a], inf));
                hi[a] = hi[a].max(L::select(m, o[a], ninf));
                ilo[a] = ilo[a].min(L::select(m, inv[a], inf));
                ihi[a] = ihi[a].max(L::select(m, inv[a], ninf));
                sum[a] = sum[a] + L::select(m, d[a], zero);
                negs[a] += (c.neg[a] & m).bits().count_ones();
                finite[a] &= (inv[a].abs().lt(inf) | !m).bits().count_ones() as usize == L::LANES;
            }
            tmin_lo = tmin_lo.min(L::select(m, c.tmin, inf));
            tmax_hi = tmax_hi.max(L::select(m, c.tmax, ninf));
        }
        let valid = valid as usize;
        let agree = |a: usize| negs[a] == 0 || negs[a] as usize == valid;
        let uniform_neg =
            (valid > 0 && (0..3).all(agree)).then(|| [negs[0] > 0, negs[1] > 0, negs[2] > 0]);
        let order_neg = std::array::from_fn(|a| {
            if agree(a) {
                negs[a] > 0
            } else {
                sum[a].reduce_add() < 0.0
            }
        });
        PacketInfo {
            uniform_neg,
            order_neg,
            origin_lo: lo.map(L::reduce_min),
            origin_hi: hi.map(L::reduce_max),
            inv_lo: ilo.map(L::reduce_min),
            inv_hi: ihi.map(L::reduce_max),
            ia_axis: std::array::from_fn(|a| finite[a] && agree(a) && valid > 0),
            tmin_lo: tmin_lo.reduce_min(),
            tmax_hi: tmax_hi.reduce_max(),
            valid,
            finite_inv: finite.iter().all(|&f| f),
        }
    }

    #[test]
    fn packet_info_matches_the_popcount_form() {
        use wide::{f32x4, f32x8, f32x16};
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        let pick = |choices: &[f32], r: u32| choices[r as usize % choices.len()];
        fn check<L: Lanes>(rays: &[Ray]) {
            let soa = RaySoA::new(rays, None);
            let stream = RayStream::new(rays, &soa);
            let positions: Vec<u32> = (0..rays.len() as u32).collect();
            let chunks: Vec<RayChunk<L>> = positions
                .chunks(L::LANES)
                .map(|p| RayChunk::load(&stream, p))
                .collect();
            assert_eq!(
                format!("{:?}", PacketInfo::of(&chunks)),
                format!("{:?}", reference_info(&chunks)),
                "{} lanes, rays {rays:?}",
                L::LANES
            );
        }
        for trial in 0..400 {
            let n = 1 + next() as usize % 64;
            // Mostly one octant (as packets are grouped), sometimes mixed.
            let mixed = trial % 3 == 0;
            let rays: Vec<Ray> = (0..n)
                .map(|_| {
                    let mut c = || {
                        let r = next();
                        pick(&[0.5, -0.5, 0.0, -0.0, 1e-30, 3.0, -2.0], r)
                    };
                    let o = Vec3::new(c(), c(), c());
                    let mut d = Vec3::new(c(), c(), c());
                    if !mixed {
                        d = d.abs();
                    }
                    let (tmin, tmax) = if next() % 7 == 0 {
                        (1.0, 0.5)
                    } else {
                        (0.0, 10.0)
                    };
                    Ray::new(o, d, tmin, tmax)
                })
                .collect();
            check::<f32x4>(&rays);
            check::<f32x8>(&rays);
            check::<f32x16>(&rays);
        }
    }
}
