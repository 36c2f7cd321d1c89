//! Embree 3 (Intel's ray-tracing kernels, the system `libembree3`) behind
//! volley's [`Accelerator`] interface, so the report measures it beside
//! volley's own structures on the same rays.
//!
//! Only for comparison (feature `embree`): the tracing library never calls
//! Embree. The bindings in `ffi` are written from the declarations of the
//! Embree 3.13 headers (`embree3/rtcore_*.h`) and cover only the calls used
//! here. Each accelerator is one triangle geometry (geometry id 0) whose
//! primitive `i` is the scene's triangle `i`, built at one of Embree's build
//! qualities, optionally with the robust scene flag, and traced with one of
//! Embree's ray query calls:
//! - `1`: `rtcIntersect1` per ray;
//! - `8`, `16`: `rtcIntersect8` and `rtcIntersect16` packets, of consecutive
//!   rays in [`Accelerator::trace`] and of 4 × 2 and 4 × 4 screen tiles
//!   (clipped at the image's edges) in [`Accelerator::trace_image`] and for
//!   image streams;
//! - `1m`: `rtcIntersect1M` streams of up to [`STREAM_BLOCK`] rays.
//!
//! Copying volley's rays into Embree's ray structures and its hits back
//! (into `Option<Hit>`s or SoA hit columns) happens inside each trace call:
//! it is part of what a user of Embree pays.
//! Image traces use the coherent intersection context flag, other traces the
//! incoherent one (`RTCIntersectContextFlags`, rtcInitIntersectContext(3)).
//!
//! Where this differs from the benchmark protocol, after the Embree 3 manual
//! pages cited and the Debian build's own checks:
//! - Rays that fail [`Ray::validate`], and rays with an origin or direction
//!   coordinate beyond Embree's `FLT_LARGE` (1.844e18) in magnitude, are never
//!   passed to Embree: they miss (masked off in packets, left out of
//!   streams). The Debian build asserts on the latter and would abort.
//! - The ray's `(tmin, tmax]` becomes Embree's `[tnear, tfar]` with `tnear =
//!   max(tmin, 0)`: Embree takes only segments within `[0, inf]`
//!   (rtcIntersect1(3)) and the Debian build asserts `tnear >= 0`, so hits
//!   behind the origin that a negative `tmin` admits are not found. The
//!   manual makes no promise for hits at exactly `tnear` or `tfar`; with this
//!   build the robust scene flag counts a hit at exactly `tnear` (a ray that
//!   starts on a triangle with `tmin = 0` hits it at `t = 0`), the default
//!   mode does not, and both count one at exactly `tfar`.
//! - Hits report Embree's `tfar` as `t` and its barycentric `u`, `v` (the
//!   weights of the second and third vertex, as in volley's [`Hit`]; see
//!   `RTC_GEOMETRY_TYPE_TRIANGLE(3)`). Among hits at equal `t`, Embree does
//!   not promise the protocol's lower-id rule.
//! - Triangles are double-sided (backface culling is off in the Debian
//!   build). Embree leaves out of the build, silently, every triangle with a
//!   NaN, infinite or huge coordinate (rtcCommitScene(3)), so such a
//!   triangle never hits and its id is never reported. An empty triangle
//!   list builds an empty scene that every ray misses.

use crate::accel::Accelerator;
use crate::accel::spec::{AccelSpec, EmbreeCall as Call, EmbreeQuality, EmbreeSpec};
use crate::geometry::Triangle;
use crate::hits::HitColumns;
use crate::packet::RayStream;
use crate::ray::{Hit, Ray};
use std::ffi::c_void;
use std::mem::MaybeUninit;
use std::ptr;
use std::sync::Arc;
use std::sync::atomic::{AtomicIsize, Ordering};
use std::time::Instant;

/// Embree's build qualities by stable name (`RTCBuildQuality`).
/// Rays per `rtcIntersect1M` call, in a reused stack buffer.
pub const STREAM_BLOCK: usize = 256;

/// Hand-written bindings of the part of the Embree 3.13.5 API used here.
mod ffi {
    use std::ffi::{c_char, c_int, c_uint, c_void};
    use std::marker::{PhantomData, PhantomPinned};

    /// `RTC_MAX_INSTANCE_LEVEL_COUNT` of the Debian build (`rtcore_config.h`).
    pub const RTC_MAX_INSTANCE_LEVEL_COUNT: usize = 1;
    pub const RTC_INVALID_GEOMETRY_ID: c_uint = c_uint::MAX;

    // C enums, passed as their (32-bit) values.
    pub type RTCError = c_uint;
    pub type RTCDeviceProperty = c_uint;
    pub type RTCBuildQuality = c_uint;
    pub type RTCSceneFlags = c_uint;
    pub type RTCGeometryType = c_uint;
    pub type RTCBufferType = c_uint;
    pub type RTCFormat = c_uint;
    pub type RTCIntersectContextFlags = c_uint;

    pub const RTC_DEVICE_PROPERTY_VERSION: RTCDeviceProperty = 0;
    pub const RTC_BUILD_QUALITY_MEDIUM: RTCBuildQuality = 1;
    pub const RTC_BUILD_QUALITY_HIGH: RTCBuildQuality = 2;
    pub const RTC_SCENE_FLAG_NONE: RTCSceneFlags = 0;
    pub const RTC_SCENE_FLAG_ROBUST: RTCSceneFlags = 1 << 2;
    pub const RTC_GEOMETRY_TYPE_TRIANGLE: RTCGeometryType = 0;
    pub const RTC_GEOMETRY_TYPE_INSTANCE: RTCGeometryType = 121;
    pub const RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR: RTCFormat = 0x9234;
    pub const RTC_BUFFER_TYPE_INDEX: RTCBufferType = 0;
    pub const RTC_BUFFER_TYPE_VERTEX: RTCBufferType = 1;
    pub const RTC_FORMAT_UINT3: RTCFormat = 0x5003;
    pub const RTC_FORMAT_FLOAT3: RTCFormat = 0x9003;
    pub const RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT: RTCIntersectContextFlags = 0;
    pub const RTC_INTERSECT_CONTEXT_FLAG_COHERENT: RTCIntersectContextFlags = 1;

    /// `RTCError` names, by value.
    pub const ERROR_NAMES: [&str; 7] = [
        "RTC_ERROR_NONE",
        "RTC_ERROR_UNKNOWN",
        "RTC_ERROR_INVALID_ARGUMENT",
        "RTC_ERROR_INVALID_OPERATION",
        "RTC_ERROR_OUT_OF_MEMORY",
        "RTC_ERROR_UNSUPPORTED_CPU",
        "RTC_ERROR_CANCELLED",
    ];

    /// An opaque Embree object (the `RTC*Ty` structs the handles point to).
    #[repr(C)]
    pub struct Opaque {
        _data: [u8; 0],
        _marker: PhantomData<(*mut u8, PhantomPinned)>,
    }
    pub type RTCDevice = *mut Opaque;
    pub type RTCScene = *mut Opaque;
    pub type RTCGeometry = *mut Opaque;

    /// `RTCMemoryMonitorFunction`.
    pub type RTCMemoryMonitorFunction =
        Option<unsafe extern "C" fn(user_ptr: *mut c_void, bytes: isize, post: bool) -> bool>;
    /// `RTCFilterFunctionN` (its argument struct is never used here).
    pub type RTCFilterFunctionN = Option<unsafe extern "C" fn(args: *const c_void)>;

    /// `RTCIntersectContext` with `RTC_MAX_INSTANCE_LEVEL_COUNT == 1` and
    /// `RTC_MIN_WIDTH == 0`: no `instStackSize`, no `minWidthDistanceFactor`.
    #[repr(C)]
    pub struct RTCIntersectContext {
        pub flags: RTCIntersectContextFlags,
        pub filter: RTCFilterFunctionN,
        pub inst_id: [c_uint; RTC_MAX_INSTANCE_LEVEL_COUNT],
    }

    /// The inline `rtcInitIntersectContext` of `rtcore_common.h`, with the
    /// given flags instead of always incoherent.
    pub fn init_intersect_context(flags: RTCIntersectContextFlags) -> RTCIntersectContext {
        RTCIntersectContext {
            flags,
            filter: None,
            inst_id: [RTC_INVALID_GEOMETRY_ID; RTC_MAX_INSTANCE_LEVEL_COUNT],
        }
    }

    /// `RTCRay`.
    #[repr(C, align(16))]
    #[derive(Clone, Copy)]
    pub struct RTCRay {
        pub org_x: f32,
        pub org_y: f32,
        pub org_z: f32,
        pub tnear: f32,
        pub dir_x: f32,
        pub dir_y: f32,
        pub dir_z: f32,
        pub time: f32,
        pub tfar: f32,
        pub mask: c_uint,
        pub id: c_uint,
        pub flags: c_uint,
    }

    /// `RTCHit`.
    #[repr(C, align(16))]
    #[derive(Clone, Copy)]
    pub struct RTCHit {
        pub ng_x: f32,
        pub ng_y: f32,
        pub ng_z: f32,
        pub u: f32,
        pub v: f32,
        pub prim_id: c_uint,
        pub geom_id: c_uint,
        pub inst_id: [c_uint; RTC_MAX_INSTANCE_LEVEL_COUNT],
    }

    /// `RTCRayHit`.
    #[repr(C)]
    #[derive(Clone, Copy)]
    pub struct RTCRayHit {
        pub ray: RTCRay,
        pub hit: RTCHit,
    }

    /// `RTCRayNt<N>` (the C++ helper template): the ray fields of a packet
    /// of `N` rays, structure of arrays. Alignment comes from the wrapper.
    #[repr(C)]
    pub struct RTCRayNt<const N: usize> {
        pub org_x: [f32; N],
        pub org_y: [f32; N],
        pub org_z: [f32; N],
        pub tnear: [f32; N],
        pub dir_x: [f32; N],
        pub dir_y: [f32; N],
        pub dir_z: [f32; N],
        pub time: [f32; N],
        pub tfar: [f32; N],
        pub mask: [c_uint; N],
        pub id: [c_uint; N],
        pub flags: [c_uint; N],
    }

    /// `RTCHitNt<N>`: the hit fields of a packet of `N` rays.
    #[repr(C)]
    pub struct RTCHitNt<const N: usize> {
        pub ng_x: [f32; N],
        pub ng_y: [f32; N],
        pub ng_z: [f32; N],
        pub u: [f32; N],
        pub v: [f32; N],
        pub prim_id: [c_uint; N],
        pub geom_id: [c_uint; N],
        pub inst_id: [[c_uint; N]; RTC_MAX_INSTANCE_LEVEL_COUNT],
    }

    /// `RTCRayHitNt<N>`.
    #[repr(C)]
    pub struct RTCRayHitNt<const N: usize> {
        pub ray: RTCRayNt<N>,
        pub hit: RTCHitNt<N>,
    }

    impl<const N: usize> RTCRayHitNt<N> {
        /// Every field zero, every geometry id invalid.
        pub const fn new() -> Self {
            RTCRayHitNt {
                ray: RTCRayNt {
                    org_x: [0.0; N],
                    org_y: [0.0; N],
                    org_z: [0.0; N],
                    tnear: [0.0; N],
                    dir_x: [0.0; N],
                    dir_y: [0.0; N],
                    dir_z: [0.0; N],
                    time: [0.0; N],
                    tfar: [0.0; N],
                    mask: [0; N],
                    id: [0; N],
                    flags: [0; N],
                },
                hit: RTCHitNt {
                    ng_x: [0.0; N],
                    ng_y: [0.0; N],
                    ng_z: [0.0; N],
                    u: [0.0; N],
                    v: [0.0; N],
                    prim_id: [RTC_INVALID_GEOMETRY_ID; N],
                    geom_id: [RTC_INVALID_GEOMETRY_ID; N],
                    inst_id: [[RTC_INVALID_GEOMETRY_ID; N]; RTC_MAX_INSTANCE_LEVEL_COUNT],
                },
            }
        }
    }

    /// `RTCRayHit8`: `RTCRay8` and `RTCHit8`, each aligned to 32 bytes; the
    /// hit half starts at a multiple of 32, so one outer alignment gives the
    /// same layout.
    #[repr(C, align(32))]
    pub struct RTCRayHit8(pub RTCRayHitNt<8>);

    /// `RTCRayHit16`: as [`RTCRayHit8`], aligned to 64 bytes.
    #[repr(C, align(64))]
    pub struct RTCRayHit16(pub RTCRayHitNt<16>);

    /// A packet's valid mask: one `int` per ray, `-1` active, `0` inactive
    /// (rtcIntersect4/8/16(3)), aligned as the widest packet.
    #[repr(C, align(64))]
    pub struct Valid<const N: usize>(pub [c_int; N]);

    const _: () = {
        use std::mem::{align_of, offset_of, size_of};
        assert!(size_of::<RTCRay>() == 48 && align_of::<RTCRay>() == 16);
        assert!(size_of::<RTCHit>() == 32 && align_of::<RTCHit>() == 16);
        assert!(size_of::<RTCRayHit>() == 80 && align_of::<RTCRayHit>() == 16);
        assert!(offset_of!(RTCRayHit, hit) == 48);
        assert!(offset_of!(RTCRay, tfar) == 32 && offset_of!(RTCHit, geom_id) == 24);
        assert!(size_of::<RTCRayHit8>() == 640 && align_of::<RTCRayHit8>() == 32);
        assert!(offset_of!(RTCRayHitNt<8>, hit) == 384);
        assert!(size_of::<RTCRayHit16>() == 1280 && align_of::<RTCRayHit16>() == 64);
        assert!(offset_of!(RTCRayHitNt<16>, hit) == 768);
        assert!(size_of::<RTCIntersectContext>() == 24 && align_of::<RTCIntersectContext>() == 8);
        assert!(offset_of!(RTCIntersectContext, inst_id) == 16);
    };

    #[link(name = "embree3")]
    unsafe extern "C" {
        pub fn rtcNewDevice(config: *const c_char) -> RTCDevice;
        pub fn rtcReleaseDevice(device: RTCDevice);
        pub fn rtcGetDeviceError(device: RTCDevice) -> RTCError;
        pub fn rtcGetDeviceProperty(device: RTCDevice, prop: RTCDeviceProperty) -> isize;
        pub fn rtcSetDeviceMemoryMonitorFunction(
            device: RTCDevice,
            memory_monitor: RTCMemoryMonitorFunction,
            user_ptr: *mut c_void,
        );
        pub fn rtcNewScene(device: RTCDevice) -> RTCScene;
        pub fn rtcReleaseScene(scene: RTCScene);
        pub fn rtcSetSceneFlags(scene: RTCScene, flags: RTCSceneFlags);
        pub fn rtcSetSceneBuildQuality(scene: RTCScene, quality: RTCBuildQuality);
        pub fn rtcNewGeometry(device: RTCDevice, kind: RTCGeometryType) -> RTCGeometry;
        pub fn rtcSetNewGeometryBuffer(
            geometry: RTCGeometry,
            kind: RTCBufferType,
            slot: c_uint,
            format: RTCFormat,
            byte_stride: usize,
            item_count: usize,
        ) -> *mut c_void;
        pub fn rtcSetGeometryBuildQuality(geometry: RTCGeometry, quality: RTCBuildQuality);
        pub fn rtcCommitGeometry(geometry: RTCGeometry);
        pub fn rtcAttachGeometry(scene: RTCScene, geometry: RTCGeometry) -> c_uint;
        pub fn rtcSetGeometryInstancedScene(geometry: RTCGeometry, scene: RTCScene);
        pub fn rtcSetGeometryTransform(
            geometry: RTCGeometry,
            time_step: c_uint,
            format: RTCFormat,
            xfm: *const c_void,
        );
        pub fn rtcReleaseGeometry(geometry: RTCGeometry);
        pub fn rtcCommitScene(scene: RTCScene);
        pub fn rtcIntersect1(
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            rayhit: *mut RTCRayHit,
        );
        pub fn rtcIntersect8(
            valid: *const c_int,
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            rayhit: *mut RTCRayHit8,
        );
        pub fn rtcIntersect16(
            valid: *const c_int,
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            rayhit: *mut RTCRayHit16,
        );
        pub fn rtcIntersect1M(
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            rayhit: *mut RTCRayHit,
            m: c_uint,
            byte_stride: usize,
        );
    }

    /// A packet type of `N` rays and its `rtcIntersect{N}`.
    pub trait Packet<const N: usize> {
        fn new() -> Self;
        fn lanes(&mut self) -> &mut RTCRayHitNt<N>;
        /// # Safety
        /// `scene` is a live, committed scene and `context` an initialized
        /// intersection context.
        unsafe fn intersect(
            valid: &Valid<N>,
            scene: RTCScene,
            context: &mut RTCIntersectContext,
            packet: &mut Self,
        );
    }

    impl Packet<8> for RTCRayHit8 {
        fn new() -> Self {
            RTCRayHit8(RTCRayHitNt::new())
        }
        fn lanes(&mut self) -> &mut RTCRayHitNt<8> {
            &mut self.0
        }
        unsafe fn intersect(
            valid: &Valid<8>,
            scene: RTCScene,
            context: &mut RTCIntersectContext,
            packet: &mut Self,
        ) {
            // SAFETY: the caller passes a live committed scene and an
            // initialized context; `valid` holds 8 ints and `packet` is an
            // `RTCRayHit8` aligned to 32 bytes, as rtcIntersect8 requires.
            unsafe { rtcIntersect8(valid.0.as_ptr(), scene, context, packet) }
        }
    }

    impl Packet<16> for RTCRayHit16 {
        fn new() -> Self {
            RTCRayHit16(RTCRayHitNt::new())
        }
        fn lanes(&mut self) -> &mut RTCRayHitNt<16> {
            &mut self.0
        }
        unsafe fn intersect(
            valid: &Valid<16>,
            scene: RTCScene,
            context: &mut RTCIntersectContext,
            packet: &mut Self,
        ) {
            // SAFETY: as for `RTCRayHit8`: 16 ints of valid mask and a
            // packet aligned to 64 bytes, as rtcIntersect16 requires.
            unsafe { rtcIntersect16(valid.0.as_ptr(), scene, context, packet) }
        }
    }
}

impl Call {
    /// The Embree function of the call.
    fn function(self) -> &'static str {
        match self {
            Call::One => "rtcIntersect1",
            Call::Packet8 => "rtcIntersect8",
            Call::Packet16 => "rtcIntersect16",
            Call::Stream => "rtcIntersect1M",
        }
    }
}

/// Bytes the device's objects hold, from Embree's memory monitor callback
/// (rtcSetDeviceMemoryMonitorFunction(3)), which may run on several threads
/// at once during a build.
#[derive(Default)]
struct Memory {
    current: AtomicIsize,
    peak: AtomicIsize,
}

/// The `RTCMemoryMonitorFunction`: adds the allocated (positive) or freed
/// (negative) bytes and allows every allocation.
unsafe extern "C" fn memory_monitor(user_ptr: *mut c_void, bytes: isize, _post: bool) -> bool {
    // SAFETY: `user_ptr` is the `Memory` that `Embree::build` registered; the
    // `Embree` value keeps it alive (an `Arc`) until after it has released
    // its device, after which Embree no longer calls this. Only shared
    // access, to atomics.
    let m = unsafe { &*user_ptr.cast_const().cast::<Memory>() };
    let now = m.current.fetch_add(bytes, Ordering::Relaxed) + bytes;
    m.peak.fetch_max(now, Ordering::Relaxed);
    true
}

/// An Embree scene of triangles and the call that traces it.
pub struct Embree {
    name: String,
    /// Created for this value only (not shared in a `OnceLock`): the memory
    /// monitor is per device, so a device of its own gives each scene its
    /// own byte count even when several are built at once, and dropping the
    /// value frees everything. Creating it is not part of the build time.
    device: ffi::RTCDevice,
    /// Null until created (so that `Drop` can clean up a failed build).
    scene: ffi::RTCScene,
    /// An instanced scene's meshes, one Embree scene each, placed in
    /// `scene` by instance geometries (geometry id = instance id).
    meshes: Vec<ffi::RTCScene>,
    /// Per instance, the scene id of its mesh's first triangle (empty for
    /// a scene of triangles alone).
    first_of_instance: Vec<u32>,
    call: Call,
    quality: EmbreeQuality,
    robust: bool,
    prims: usize,
    build_ms: f64,
    bytes: usize,
    peak_bytes: usize,
    version: String,
    memory: Arc<Memory>,
}

// SAFETY: the handles are owned by this value alone and Embree objects are
// not tied to the thread that made them, so the value can move between
// threads. Once committed, a scene is only read: Embree's ray queries
// (rtcIntersect*) may run on the same scene from many threads at once, and
// nothing here changes it after `build`. `Memory` is atomics.
unsafe impl Send for Embree {}
// SAFETY: see `Send`.
unsafe impl Sync for Embree {}

impl Drop for Embree {
    fn drop(&mut self) {
        // SAFETY: the scene (when made), the meshes' scenes and the device
        // are live handles this value holds one reference to each and
        // releases once, scenes first (an instance holds a reference of its
        // own to its mesh's scene, so the order among scenes is free).
        // The memory monitor's `Memory` outlives both (dropped after this).
        unsafe {
            if !self.scene.is_null() {
                ffi::rtcReleaseScene(self.scene);
            }
            for &m in &self.meshes {
                ffi::rtcReleaseScene(m);
            }
            ffi::rtcReleaseDevice(self.device);
        }
    }
}

/// The device's pending error, if any, as a message naming `what` failed.
fn check(device: ffi::RTCDevice, what: &str) -> Result<(), String> {
    // SAFETY: `device` is a live device (or null, which asks for the error of
    // the last `rtcNewDevice` on this thread); the call only reads and clears
    // this thread's error code.
    let code = unsafe { ffi::rtcGetDeviceError(device) };
    if code == 0 {
        Ok(())
    } else {
        Err(error_message(what, code))
    }
}

fn error_message(what: &str, code: ffi::RTCError) -> String {
    let name = ffi::ERROR_NAMES
        .get(code as usize)
        .copied()
        .unwrap_or("unknown error code");
    format!("embree: {what} failed with error {code} ({name})")
}

/// Embree's `FLT_LARGE` (1.844e18): it leaves primitives with a larger coordinate out
/// of the build (rtcCommitScene(3)), and the Debian build asserts that a
/// ray's origin and direction stay within it (`ray.valid()`), aborting the
/// process otherwise.
const FLT_LARGE: f32 = 1.844e18;

/// Whether a ray may be passed to Embree: it passes [`Ray::validate`] and
/// no coordinate of its origin or direction exceeds [`FLT_LARGE`] in
/// magnitude. Other rays miss without being traced.
#[inline(always)]
fn traceable(r: &Ray) -> bool {
    r.validate().is_ok()
        && r.origin.abs().max_element() <= FLT_LARGE
        && r.dir.abs().max_element() <= FLT_LARGE
}

/// Embree's `tnear` for a traceable ray: `tmin`, raised to 0 when negative.
/// Embree takes only segments within `[0, inf]` (rtcIntersect1(3)), and the
/// Debian build asserts `tnear >= 0`, aborting the process otherwise.
#[inline(always)]
fn tnear(r: &Ray) -> f32 {
    r.tmin.max(0.0)
}

/// Embree's `RTCRayHit` for a ray: origin, direction and interval as they
/// are, every geometry mask bit set, time 0, no hit yet.
#[inline(always)]
fn ray_hit(r: &Ray) -> ffi::RTCRayHit {
    ffi::RTCRayHit {
        ray: ffi::RTCRay {
            org_x: r.origin.x,
            org_y: r.origin.y,
            org_z: r.origin.z,
            tnear: tnear(r),
            dir_x: r.dir.x,
            dir_y: r.dir.y,
            dir_z: r.dir.z,
            time: 0.0,
            tfar: r.tmax,
            mask: u32::MAX,
            id: 0,
            flags: 0,
        },
        hit: ffi::RTCHit {
            ng_x: 0.0,
            ng_y: 0.0,
            ng_z: 0.0,
            u: 0.0,
            v: 0.0,
            prim_id: ffi::RTC_INVALID_GEOMETRY_ID,
            geom_id: ffi::RTC_INVALID_GEOMETRY_ID,
            inst_id: [ffi::RTC_INVALID_GEOMETRY_ID; ffi::RTC_MAX_INSTANCE_LEVEL_COUNT],
        },
    }
}

/// The hit of a traced `RTCRayHit`: none while the geometry id is invalid;
/// the instance id (of an instanced scene) as Embree gives it.
#[inline(always)]
fn hit_of(rh: &ffi::RTCRayHit) -> Option<Hit> {
    (rh.hit.geom_id != ffi::RTC_INVALID_GEOMETRY_ID).then_some(Hit {
        instance: rh.hit.inst_id[0],
        ..Hit::new(rh.hit.prim_id, rh.ray.tfar, rh.hit.u, rh.hit.v)
    })
}

/// Sets lane `k` of a packet to ray `r` (as [`ray_hit`]).
#[inline(always)]
fn set_lane<const N: usize>(p: &mut ffi::RTCRayHitNt<N>, k: usize, r: &Ray) {
    let ray = &mut p.ray;
    ray.org_x[k] = r.origin.x;
    ray.org_y[k] = r.origin.y;
    ray.org_z[k] = r.origin.z;
    ray.tnear[k] = tnear(r);
    ray.dir_x[k] = r.dir.x;
    ray.dir_y[k] = r.dir.y;
    ray.dir_z[k] = r.dir.z;
    ray.time[k] = 0.0;
    ray.tfar[k] = r.tmax;
    ray.mask[k] = u32::MAX;
    ray.id[k] = 0;
    ray.flags[k] = 0;
    p.hit.geom_id[k] = ffi::RTC_INVALID_GEOMETRY_ID;
}

/// The hit of lane `k` of a traced packet.
#[inline(always)]
fn lane_hit<const N: usize>(p: &ffi::RTCRayHitNt<N>, k: usize) -> Option<Hit> {
    (p.hit.geom_id[k] != ffi::RTC_INVALID_GEOMETRY_ID).then_some(Hit {
        instance: p.hit.inst_id[0][k],
        ..Hit::new(p.hit.prim_id[k], p.ray.tfar[k], p.hit.u[k], p.hit.v[k])
    })
}

impl Embree {
    /// Builds `embree-{quality}[-robust]-{call}` over `tris`; an error when
    /// Embree reports one (with its `rtcGetDeviceError` code). The build time covers the scene, the
    /// geometry (its buffers filled from `tris`) and the commit, not the
    /// device.
    pub fn build(spec: EmbreeSpec, tris: &[Triangle]) -> Result<Embree, String> {
        Self::build_placed(spec, tris, &[], &[])
    }

    /// A hit as the scene names it: in an instanced scene, the mesh's
    /// triangle id made the scene's and the instance kept; else no instance.
    #[inline(always)]
    fn in_scene(&self, h: Option<Hit>) -> Option<Hit> {
        let h = h?;
        Some(match self.first_of_instance.get(h.instance as usize) {
            Some(&first) => Hit {
                prim: h.prim + first,
                ..h
            },
            None => Hit {
                instance: crate::ray::NO_INSTANCE,
                ..h
            },
        })
    }

    /// [`Embree::build`] of an instanced scene: each mesh (`spans` of
    /// `tris`) a scene of its own, built once, and a top-level scene of
    /// one instance geometry per instance, with its transform. Empty
    /// `instances`: the triangles alone, as [`Embree::build`].
    pub fn build_placed(
        spec: EmbreeSpec,
        tris: &[Triangle],
        spans: &[crate::scene::ObjectSpan],
        instances: &[crate::bvh::instance::Instance],
    ) -> Result<Embree, String> {
        let EmbreeSpec {
            quality,
            robust,
            call,
        } = spec;
        // SAFETY: a null configuration string selects the default settings
        // (rtcNewDevice(3)).
        let device = unsafe { ffi::rtcNewDevice(ptr::null()) };
        if device.is_null() {
            check(ptr::null_mut(), "rtcNewDevice")?;
            return Err("embree: rtcNewDevice returned no device".to_string());
        }
        let memory = Arc::new(Memory::default());
        // From here on, `Drop` releases what was made.
        let mut e = Embree {
            name: AccelSpec::Embree(spec).to_string(),
            device,
            scene: ptr::null_mut(),
            meshes: Vec::new(),
            first_of_instance: Vec::new(),
            call,
            quality,
            robust,
            prims: tris.len(),
            build_ms: 0.0,
            bytes: 0,
            peak_bytes: 0,
            version: String::new(),
            memory,
        };
        // SAFETY: `device` is live; `memory_monitor` has the signature of
        // `RTCMemoryMonitorFunction`, and its user pointer, the `Memory` in
        // `e.memory`, lives until after `e` releases the device.
        unsafe {
            ffi::rtcSetDeviceMemoryMonitorFunction(
                device,
                Some(memory_monitor),
                Arc::as_ptr(&e.memory).cast_mut().cast(),
            )
        };
        // SAFETY: `device` is live; the call only reads a property.
        let v = unsafe { ffi::rtcGetDeviceProperty(device, ffi::RTC_DEVICE_PROPERTY_VERSION) };
        e.version = format!("{}.{}.{}", v / 10000, v / 100 % 100, v % 100);
        check(device, "rtcSetDeviceMemoryMonitorFunction")?;

        let build_quality = match quality {
            EmbreeQuality::High => ffi::RTC_BUILD_QUALITY_HIGH,
            EmbreeQuality::Medium => ffi::RTC_BUILD_QUALITY_MEDIUM,
        };
        let flags = if robust {
            ffi::RTC_SCENE_FLAG_ROBUST
        } else {
            ffi::RTC_SCENE_FLAG_NONE
        };
        let start = Instant::now();
        e.scene = e.new_scene(flags, build_quality)?;
        if instances.is_empty() {
            if !tris.is_empty() {
                e.attach_triangles(e.scene, tris, build_quality)?;
            }
        } else {
            e.prims = instances
                .iter()
                .map(|i| spans[i.object as usize].ids.len())
                .sum();
            for span in spans {
                let mesh = e.new_scene(flags, build_quality)?;
                e.meshes.push(mesh);
                let own = &tris[span.ids.start as usize..span.ids.end as usize];
                if !own.is_empty() {
                    e.attach_triangles(mesh, own, build_quality)?;
                }
                // SAFETY: `mesh` is live; committing builds its BVH.
                unsafe { ffi::rtcCommitScene(mesh) };
                check(device, "rtcCommitScene (mesh)")?;
            }
            for (i, inst) in instances.iter().enumerate() {
                e.attach_instance(i, inst, build_quality)?;
                e.first_of_instance
                    .push(spans[inst.object as usize].ids.start);
            }
        }
        // SAFETY: `e.scene` is live; committing builds its BVH.
        unsafe { ffi::rtcCommitScene(e.scene) };
        check(device, "rtcCommitScene")?;
        e.build_ms = start.elapsed().as_secs_f64() * 1e3;
        e.bytes = e.memory.current.load(Ordering::Relaxed).max(0) as usize;
        e.peak_bytes = e.memory.peak.load(Ordering::Relaxed).max(0) as usize;
        Ok(e)
    }

    /// A new scene with the build's flags and quality, held by `self`'s
    /// caller (released by `Drop` once stored in `self`).
    fn new_scene(
        &self,
        flags: ffi::RTCSceneFlags,
        quality: ffi::RTCBuildQuality,
    ) -> Result<ffi::RTCScene, String> {
        // SAFETY: `self.device` is live.
        let scene = unsafe { ffi::rtcNewScene(self.device) };
        check(self.device, "rtcNewScene")?;
        if scene.is_null() {
            return Err("embree: rtcNewScene returned no scene".to_string());
        }
        // SAFETY: `scene` is a live scene, not yet committed.
        unsafe {
            ffi::rtcSetSceneFlags(scene, flags);
            ffi::rtcSetSceneBuildQuality(scene, quality);
        }
        if let Err(e) = check(self.device, "rtcSetSceneFlags/rtcSetSceneBuildQuality") {
            // SAFETY: `scene` is live and this function holds its one reference.
            unsafe { ffi::rtcReleaseScene(scene) };
            return Err(e);
        }
        Ok(scene)
    }

    /// Places instance `i` in the top-level scene: an instance geometry of
    /// its mesh's scene with its transform (3×4, column-major; the
    /// identity for none), attached as geometry `i`.
    fn attach_instance(
        &mut self,
        i: usize,
        inst: &crate::bvh::instance::Instance,
        quality: ffi::RTCBuildQuality,
    ) -> Result<(), String> {
        let mesh = *self.meshes.get(inst.object as usize).ok_or_else(|| {
            format!(
                "embree: instance {i} places mesh {}, which does not exist",
                inst.object
            )
        })?;
        let m = inst.to_world.unwrap_or(glam::Affine3A::IDENTITY);
        let mut xfm = [0f32; 12];
        xfm[..9].copy_from_slice(&m.matrix3.to_cols_array());
        xfm[9..].copy_from_slice(&m.translation.to_array());
        // SAFETY: `self.device` is live.
        let geom = unsafe { ffi::rtcNewGeometry(self.device, ffi::RTC_GEOMETRY_TYPE_INSTANCE) };
        check(self.device, "rtcNewGeometry (instance)")?;
        if geom.is_null() {
            return Err("embree: rtcNewGeometry returned no geometry".to_string());
        }
        // SAFETY: `geom` is a live instance geometry and `mesh` a live,
        // committed scene; `xfm` holds the 12 floats of the
        // RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR layout, which Embree copies
        // (rtcSetGeometryTransform(3)). `self.scene` is live.
        let id = unsafe {
            ffi::rtcSetGeometryInstancedScene(geom, mesh);
            ffi::rtcSetGeometryTransform(
                geom,
                0,
                ffi::RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR,
                xfm.as_ptr().cast(),
            );
            ffi::rtcSetGeometryBuildQuality(geom, quality);
            ffi::rtcCommitGeometry(geom);
            let id = ffi::rtcAttachGeometry(self.scene, geom);
            ffi::rtcReleaseGeometry(geom);
            id
        };
        check(self.device, "rtcAttachGeometry (instance)")?;
        if id as usize != i {
            return Err(format!("embree: instance {i} got geometry id {id}"));
        }
        Ok(())
    }

    /// Makes the triangle geometry (three vertices of its own per triangle,
    /// indices `3i, 3i + 1, 3i + 2`), commits it and attaches it to `scene`
    /// as geometry 0.
    fn attach_triangles(
        &mut self,
        scene: ffi::RTCScene,
        tris: &[Triangle],
        quality: ffi::RTCBuildQuality,
    ) -> Result<(), String> {
        let vertices = tris
            .len()
            .checked_mul(3)
            .filter(|&n| n <= u32::MAX as usize)
            .ok_or_else(|| {
                format!(
                    "embree: {} triangles exceed 32-bit vertex indices",
                    tris.len()
                )
            })?;
        // SAFETY: `self.device` is live.
        let geom = unsafe { ffi::rtcNewGeometry(self.device, ffi::RTC_GEOMETRY_TYPE_TRIANGLE) };
        check(self.device, "rtcNewGeometry")?;
        if geom.is_null() {
            return Err("embree: rtcNewGeometry returned no geometry".to_string());
        }
        let result = self.fill_geometry(scene, geom, tris, vertices, quality);
        // SAFETY: `geom` is live and this function holds its one reference;
        // once attached, the scene holds its own.
        unsafe { ffi::rtcReleaseGeometry(geom) };
        result
    }

    fn fill_geometry(
        &mut self,
        scene: ffi::RTCScene,
        geom: ffi::RTCGeometry,
        tris: &[Triangle],
        vertices: usize,
        quality: ffi::RTCBuildQuality,
    ) -> Result<(), String> {
        // SAFETY: `geom` is a live triangle geometry; Embree allocates the
        // buffer (padded so that its last element can be read with a 16-byte
        // load, rtcSetNewGeometryBuffer(3)) and owns it.
        let vb = unsafe {
            ffi::rtcSetNewGeometryBuffer(
                geom,
                ffi::RTC_BUFFER_TYPE_VERTEX,
                0,
                ffi::RTC_FORMAT_FLOAT3,
                12,
                vertices,
            )
        };
        check(self.device, "rtcSetNewGeometryBuffer (vertices)")?;
        // SAFETY: as for the vertex buffer; an index buffer needs no padding.
        let ib = unsafe {
            ffi::rtcSetNewGeometryBuffer(
                geom,
                ffi::RTC_BUFFER_TYPE_INDEX,
                0,
                ffi::RTC_FORMAT_UINT3,
                12,
                tris.len(),
            )
        };
        check(self.device, "rtcSetNewGeometryBuffer (indices)")?;
        let (vb, ib) = (
            vb.cast::<MaybeUninit<[f32; 3]>>(),
            ib.cast::<MaybeUninit<[u32; 3]>>(),
        );
        if vb.is_null() || ib.is_null() || !vb.is_aligned() || !ib.is_aligned() {
            return Err("embree: rtcSetNewGeometryBuffer gave no usable buffer".to_string());
        }
        // SAFETY: Embree allocated `vertices` items of 12 bytes at `vb` and
        // `tris.len()` at `ib` (checked non-null and aligned for `f32`/`u32`
        // above); nothing else touches them until the geometry is
        // committed. `MaybeUninit` because the memory starts uninitialized.
        let (vs, is) = unsafe {
            (
                std::slice::from_raw_parts_mut(vb, vertices),
                std::slice::from_raw_parts_mut(ib, tris.len()),
            )
        };
        for (i, t) in tris.iter().enumerate() {
            vs[3 * i].write(t.v0.to_array());
            vs[3 * i + 1].write(t.v1.to_array());
            vs[3 * i + 2].write(t.v2.to_array());
            let b = 3 * i as u32;
            is[i].write([b, b + 1, b + 2]);
        }
        // SAFETY: `geom` is live and its buffers are filled.
        unsafe {
            ffi::rtcSetGeometryBuildQuality(geom, quality);
            ffi::rtcCommitGeometry(geom);
        }
        check(self.device, "rtcCommitGeometry")?;
        // SAFETY: `scene` and `geom` are live, the geometry committed.
        let id = unsafe { ffi::rtcAttachGeometry(scene, geom) };
        check(self.device, "rtcAttachGeometry")?;
        if id != 0 {
            return Err(format!("embree: the triangles got geometry id {id}, not 0"));
        }
        Ok(())
    }

    /// One ray by `rtcIntersect1`; none for an invalid ray.
    #[inline(always)]
    fn one(&self, ctx: &mut ffi::RTCIntersectContext, r: &Ray) -> Option<Hit> {
        if !traceable(r) {
            return None;
        }
        let mut rh = ray_hit(r);
        // SAFETY: the scene is live and committed, `ctx` initialized and `rh`
        // an `RTCRayHit` (16-byte aligned) of a valid ray.
        unsafe { ffi::rtcIntersect1(self.scene, ctx, &mut rh) };
        self.in_scene(hit_of(&rh))
    }

    /// Traces `rays` with the call of this accelerator, in image order when
    /// `image_width` is given, and hands each ray's hit to `store(i, hit)`.
    fn run(
        &self,
        rays: &[Ray],
        image_width: Option<usize>,
        store: &mut impl FnMut(usize, Option<Hit>),
    ) {
        let flags = match image_width {
            Some(_) => ffi::RTC_INTERSECT_CONTEXT_FLAG_COHERENT,
            None => ffi::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT,
        };
        let mut ctx = ffi::init_intersect_context(flags);
        match self.call {
            Call::One => {
                for (i, r) in rays.iter().enumerate() {
                    store(i, self.one(&mut ctx, r));
                }
            }
            Call::Packet8 => {
                self.packets::<ffi::RTCRayHit8, 8>(&mut ctx, rays, image_width, 2, store)
            }
            Call::Packet16 => {
                self.packets::<ffi::RTCRayHit16, 16>(&mut ctx, rays, image_width, 4, store)
            }
            Call::Stream => self.stream(&mut ctx, rays, store),
        }
    }

    /// Packets of `N` rays: consecutive rays, or for an image `4 ×
    /// tile_rows` tiles, clipped at the image's right and bottom edges.
    fn packets<P: ffi::Packet<N>, const N: usize>(
        &self,
        ctx: &mut ffi::RTCIntersectContext,
        rays: &[Ray],
        image_width: Option<usize>,
        tile_rows: usize,
        store: &mut impl FnMut(usize, Option<Hit>),
    ) {
        let mut lanes = [0usize; N];
        match image_width {
            Some(w) if w > 0 => {
                let tile_cols = N / tile_rows;
                let height = rays.len().div_ceil(w);
                for y0 in (0..height).step_by(tile_rows) {
                    for x0 in (0..w).step_by(tile_cols) {
                        let mut n = 0;
                        for y in y0..(y0 + tile_rows).min(height) {
                            for x in x0..(x0 + tile_cols).min(w) {
                                let i = y * w + x;
                                if i < rays.len() {
                                    lanes[n] = i;
                                    n += 1;
                                }
                            }
                        }
                        self.packet::<P, N>(ctx, rays, &lanes[..n], store);
                    }
                }
            }
            _ => {
                for start in (0..rays.len()).step_by(N) {
                    let n = N.min(rays.len() - start);
                    for (k, l) in lanes[..n].iter_mut().enumerate() {
                        *l = start + k;
                    }
                    self.packet::<P, N>(ctx, rays, &lanes[..n], store);
                }
            }
        }
    }

    /// One packet: lane `k` traces ray `lanes[k]`; lanes past `lanes.len()`
    /// and lanes of invalid rays are masked off.
    #[inline(always)]
    fn packet<P: ffi::Packet<N>, const N: usize>(
        &self,
        ctx: &mut ffi::RTCIntersectContext,
        rays: &[Ray],
        lanes: &[usize],
        store: &mut impl FnMut(usize, Option<Hit>),
    ) {
        let mut valid = ffi::Valid([0; N]);
        let mut packet = P::new();
        let mut any = false;
        for (k, &i) in lanes.iter().enumerate() {
            let r = &rays[i];
            if traceable(r) {
                valid.0[k] = -1;
                set_lane(packet.lanes(), k, r);
                any = true;
            }
        }
        if any {
            // SAFETY: the scene is live and committed and `ctx` initialized.
            unsafe { P::intersect(&valid, self.scene, ctx, &mut packet) };
        }
        let p = packet.lanes();
        for (k, &i) in lanes.iter().enumerate() {
            let hit = if valid.0[k] != 0 {
                self.in_scene(lane_hit(p, k))
            } else {
                None
            };
            store(i, hit);
        }
    }

    /// `rtcIntersect1M` over the valid rays, [`STREAM_BLOCK`] at a time in a
    /// stack buffer; invalid rays miss without being traced.
    fn stream(
        &self,
        ctx: &mut ffi::RTCIntersectContext,
        rays: &[Ray],
        store: &mut impl FnMut(usize, Option<Hit>),
    ) {
        let mut buf = [const { MaybeUninit::<ffi::RTCRayHit>::uninit() }; STREAM_BLOCK];
        let mut index = [0u32; STREAM_BLOCK];
        let mut m = 0;
        for (i, r) in rays.iter().enumerate() {
            if !traceable(r) {
                store(i, None);
                continue;
            }
            buf[m].write(ray_hit(r));
            index[m] = i as u32;
            m += 1;
            if m == STREAM_BLOCK {
                self.flush_stream(ctx, &mut buf, &index, m, store);
                m = 0;
            }
        }
        if m > 0 {
            self.flush_stream(ctx, &mut buf, &index, m, store);
        }
    }

    /// Traces `buf[..m]` (written) and stores the hit of entry `k` for ray
    /// `index[k]`.
    fn flush_stream(
        &self,
        ctx: &mut ffi::RTCIntersectContext,
        buf: &mut [MaybeUninit<ffi::RTCRayHit>; STREAM_BLOCK],
        index: &[u32; STREAM_BLOCK],
        m: usize,
        store: &mut impl FnMut(usize, Option<Hit>),
    ) {
        // SAFETY: the scene is live and committed, `ctx` initialized; the
        // first `m` entries of `buf` are written `RTCRayHit`s of valid rays,
        // 16-byte aligned and `size_of::<RTCRayHit>()` apart, as
        // rtcIntersect1M(3) requires; it reads and writes only those.
        unsafe {
            ffi::rtcIntersect1M(
                self.scene,
                ctx,
                buf.as_mut_ptr().cast(),
                m as u32,
                size_of::<ffi::RTCRayHit>(),
            )
        };
        for (slot, &i) in buf[..m].iter().zip(&index[..m]) {
            // SAFETY: the first `m` entries were written before the call.
            let rh = unsafe { slot.assume_init_ref() };
            store(i as usize, self.in_scene(hit_of(rh)));
        }
    }
}

impl Accelerator for Embree {
    fn name(&self) -> &str {
        &self.name
    }

    /// `rtcIntersect1`, whatever the call of the name.
    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        let mut ctx = ffi::init_intersect_context(ffi::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT);
        self.one(&mut ctx, ray)
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        self.closest_hit(ray).is_some()
    }

    fn trace(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        let n = rays.len().min(hits.len());
        self.run(&rays[..n], None, &mut |i, h| hits[i] = h);
    }

    fn trace_image(&self, rays: &[Ray], width: usize, hits: &mut [Option<Hit>]) {
        let n = rays.len().min(hits.len());
        self.run(&rays[..n], Some(width), &mut |i, h| hits[i] = h);
    }

    /// As [`Accelerator::trace`] or, for an image, [`Accelerator::trace_image`],
    /// storing each hit at its ray's SoA position.
    fn trace_stream_soa(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut HitColumns<'_>,
    ) {
        self.run(stream.rays, image_width, &mut |i, h| {
            hits.set(stream.position(i), h)
        });
    }

    fn build_ms(&self) -> f64 {
        self.build_ms
    }

    /// What the device's objects hold after the build, as Embree's memory
    /// monitor reports it: the BVH and the vertex and index buffers.
    fn bytes(&self) -> usize {
        self.bytes
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        vec![
            ("embree", self.version.clone()),
            ("build quality", self.quality.to_string()),
            (
                "scene flags",
                if self.robust { "robust" } else { "none" }.to_string(),
            ),
            ("call", self.call.function().to_string()),
            ("primitives", self.prims.to_string()),
            ("bytes", self.bytes.to_string()),
            ("peak build bytes", self.peak_bytes.to_string()),
            ("build ms", format!("{:.1}", self.build_ms)),
        ]
    }
}
