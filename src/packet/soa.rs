//! Rays in SoA columns, the image's tile layout, and the stream a packet
//! kernel reads.

use super::*;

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
pub(super) fn band_position(i: usize, width: usize, height: usize) -> usize {
    band_position_xy(i % width, i / width, width, height)
}

/// [`band_position`] of pixel `(x, y)`.
#[inline(always)]
pub(super) fn band_position_xy(x: usize, y: usize, width: usize, height: usize) -> usize {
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
pub(crate) const PAD: [f32; 8] = [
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
    pub(super) cols: [&'a [f32]; 8],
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

/// The SoA columns of the rays `ids` of `rays` (at most `K::LANES`): the
/// transpose into SoA form fused into a chunk's load, for streams of rays
/// alone ([`RayStream::of_rays`]). Lanes past `ids` and invalid rays become
/// inert padding, exactly as [`RaySoA::new`] makes them: the validity test
/// is [`Ray::validate`]'s, lane by lane (NaN fails every comparison, so a
/// NaN anywhere invalidates the ray).
#[inline(always)]
pub(super) fn gather_rays<K: Lanes>(rays: &[Ray], ids: &[u32]) -> [K; 8] {
    // Each ray's columns are its first 8 values (`Ray` is laid out so), one
    // row each, transposed in registers.
    let col: [K; 8] =
        K::transpose_rows(|k| ids.get(k).map_or(PAD, |&i| rays[i as usize].soa_row()));
    let inf = K::splat(f32::INFINITY);
    let zero = K::splat(0.0);
    let finite = |x: K| x.abs().lt(inf);
    let mut ok = col[6].le(col[7]) & col[7].ge(zero);
    for x in &col[..6] {
        ok = ok & finite(*x);
    }
    ok = ok & !(col[3].eq(zero) & col[4].eq(zero) & col[5].eq(zero));
    if (!ok).none() {
        return col;
    }
    std::array::from_fn(|c| K::select(ok, col[c], K::splat(PAD[c])))
}
