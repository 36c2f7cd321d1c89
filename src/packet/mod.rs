//! Ray packets: structure-of-arrays chunks of `K::LANES` rays, and packets of
//! up to `CHUNKS` such chunks for large coherent packets.
//!
//! Every lane carries its own `tmax` (shrinking as it hits), best primitive
//! id and barycentrics, and a validity mask. Invalid rays (NaN or infinite
//! origin or direction, zero direction, empty interval) and padding lanes get
//! the empty interval `tmin = +inf, tmax = -inf`, so no box or primitive test
//! can accept them and they never disturb the other lanes.
//!
//! One idea per file:
//! - `soa`: rays in SoA columns ([`RaySoA`]), the image's tile layout, and
//!   the stream a packet kernel reads ([`RayStream`]);
//! - `chunk`: one register of rays with their running closest hits
//!   ([`RayChunk`]);
//! - `schedule`: which rays form a packet: image tiles, octant groups
//!   ([`for_each_packet`], [`group_rays`]).
//!
//! What only the BVH's packets need (box planes per node, whole-packet
//! interval data) is in [`crate::bvh::packet_box`].

mod chunk;
mod schedule;
mod soa;
#[cfg(test)]
mod tests;

pub use chunk::RayChunk;
pub use schedule::{PacketGroups, for_each_packet, for_each_tile, group_rays, tile_shape};
pub(crate) use schedule::{for_each_tile_pixels, prefetch_rows};
pub(crate) use soa::PAD;
#[cfg(test)]
use soa::band_position;
pub use soa::{BAND_ROWS, BLOCK, IMAGE_BAND_ROWS, MAX_LANES, RaySoA, RayStream};
use soa::{band_position_xy, gather_rays};

use crate::ray::{NO_HIT, Ray};
use crate::scene::CameraBasis;
use crate::simd::{Lanes, Mask, V3};
