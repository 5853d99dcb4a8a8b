//! The ranges a scene's numbers must lie in (coordinates, emission, index of
//! refraction), so that every sum a render and its capture form stays finite in f32.
//! Shared by the camera's checks and the scene's loading.

/// The largest emitted radiance (`Ke`, per channel) a scene may hold. Each cluster sums
/// up to 2^31 − 1 samples in f32 (at most 3.4e38), and a sample's radiance is Ke times
/// path throughput and light-sampling factors: 1e9 leaves those factors 10^20 of room.
/// Far above any real scene's (the bundled ones use at most 4800).
pub const MAX_EMISSION: f32 = 1e9;

/// The largest scene coordinate (vertices, camera eye and target) accepted: squares and
/// sums of differences of coordinates up to 1e18 stay finite in f32 (up to 3.4e38).
pub const MAX_COORDINATE: f32 = 1e18;

/// The largest index of refraction (`Ni`) accepted.
pub const MAX_ETA: f32 = 100.0;
