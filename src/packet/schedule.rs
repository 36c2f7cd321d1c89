//! Which rays form a packet: tiles of an image, or groups of a direction
//! octant, in SoA position order.

use super::*;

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
pub(super) fn for_each_tile_corner(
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
pub(super) struct PacketScratch {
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
pub(super) fn in_position_order(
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
pub(super) fn push_tile_ids(
    ids: &mut Vec<u32>,
    width: usize,
    from: (usize, usize),
    to: (usize, usize),
) {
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
