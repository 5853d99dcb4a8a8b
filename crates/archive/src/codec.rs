//! The reversible transforms applied to a section's bytes before zstd
//! (`formats/archive.md`, "Codecs"): each turns the section into bytes a generic entropy
//! coder can see the structure of, and back, exactly.
//!
//! The floats of a capture are noise in their low mantissa bits and structure in their
//! sign, exponent and high mantissa bits; a byte-oriented coder sees that only when the
//! bytes of equal significance are next to each other (byte planes). Values that follow
//! a neighbour (an image's next pixel, a cluster's upper luminance bound after its lower
//! one) are coded as the difference from it, on an integer ordering of the floats.
//! No transform here compresses; none does I/O; every inverse checks every length it is
//! given and fails with a message, never a panic.

/// How a stream's bytes were transformed before zstd.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Codec {
    /// The bytes as they are.
    Stored = 0,
    /// Byte planes of `param`-byte words.
    Planes = 1,
    /// `CLINDEX` as one byte per pixel layer: the number of clusters it holds.
    IndexSteps = 2,
    /// `CLUSTERS` as streams: outlier bits, counts, irradiance, luminance bounds,
    /// radiance; `param` low mantissa bits of every value are zero and left out.
    Clusters = 3,
    /// Per-pixel images of `param` f32 channels, predicted from the left, upper and
    /// upper-left neighbours.
    Image = 4,
    /// `RADIANCE` predicted from the sections before it: emission + the clusters'
    /// radiance over the samples ([`radiance_forward`]).
    Radiance = 5,
}

impl Codec {
    pub fn from_code(code: u32) -> Option<Codec> {
        Some(match code {
            0 => Codec::Stored,
            1 => Codec::Planes,
            2 => Codec::IndexSteps,
            3 => Codec::Clusters,
            4 => Codec::Image,
            5 => Codec::Radiance,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Codec::Stored => "stored",
            Codec::Planes => "planes",
            Codec::IndexSteps => "index-steps",
            Codec::Clusters => "clusters",
            Codec::Image => "image",
            Codec::Radiance => "radiance",
        }
    }
}

/// Size of one `ClusterStatistics` (formats/capture.md).
const CLUSTER_BYTES: usize = 36;

/// The image size the `Image` codec predicts over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Geometry {
    pub width: usize,
    pub height: usize,
}

/// The transform of `bytes`, or `None` when this codec does not apply to them (a
/// cluster index that decreases, a length that is not whole elements): the caller
/// falls back to another codec.
pub fn forward(codec: Codec, param: u32, geometry: Geometry, bytes: &[u8]) -> Option<Vec<u8>> {
    match codec {
        Codec::Stored => Some(bytes.to_vec()),
        Codec::Planes => {
            let w = param as usize;
            (matches!(w, 2 | 4 | 8) && bytes.len().is_multiple_of(w)).then(|| to_planes(bytes, w))
        }
        Codec::IndexSteps => index_steps(bytes),
        Codec::Clusters => (param < 23 && bytes.len().is_multiple_of(CLUSTER_BYTES))
            .then(|| clusters_forward(bytes, Quantum { dropped: param }))
            .flatten(),
        // Needs the sections before it: `radiance_forward`.
        Codec::Radiance => None,
        Codec::Image => {
            let (channels, layered) = image_param(param)?;
            let plane = geometry.width * geometry.height;
            let words = bytes.len() / 4;
            (plane > 0 && bytes.len().is_multiple_of(4 * channels * plane))
                .then(|| image_forward(&words_of(bytes), channels, layered, geometry, words))
        }
    }
}

/// The length of the transform of a section of `decoded_len` bytes: what the decoder
/// bounds zstd's output to.
pub fn transformed_len(
    codec: Codec,
    param: u32,
    geometry: Geometry,
    decoded_len: u64,
) -> Result<u64, String> {
    match codec {
        Codec::Stored => Ok(decoded_len),
        Codec::Planes => {
            if !matches!(param, 2 | 4 | 8) || !decoded_len.is_multiple_of(param as u64) {
                return Err(format!(
                    "byte planes of {param}-byte words cannot hold {decoded_len} bytes"
                ));
            }
            Ok(decoded_len)
        }
        Codec::IndexSteps => {
            if decoded_len < 4 || !decoded_len.is_multiple_of(4) {
                return Err(format!("a cluster index of {decoded_len} bytes"));
            }
            Ok(decoded_len / 4 - 1)
        }
        Codec::Clusters => {
            if param >= 23 {
                return Err(format!("clusters without {param} mantissa bits"));
            }
            if !decoded_len.is_multiple_of(CLUSTER_BYTES as u64) {
                return Err(format!("{decoded_len} bytes are not whole clusters"));
            }
            let n = decoded_len / CLUSTER_BYTES as u64;
            Ok(decoded_len + n.div_ceil(8))
        }
        Codec::Radiance => {
            if param != 0 || !decoded_len.is_multiple_of(12) {
                return Err(format!(
                    "radiance of {decoded_len} bytes, parameter {param}"
                ));
            }
            Ok(decoded_len)
        }
        Codec::Image => {
            let Some((channels, _)) = image_param(param) else {
                return Err(format!("image codec parameter {param:#x}"));
            };
            let unit = 4 * channels as u64 * (geometry.width * geometry.height) as u64;
            if unit == 0 || !decoded_len.is_multiple_of(unit) {
                return Err(format!(
                    "{decoded_len} bytes are not whole {}×{} images of {param} channels",
                    geometry.width, geometry.height
                ));
            }
            Ok(decoded_len)
        }
    }
}

/// Undoes [`forward`]: `t` is exactly [`transformed_len`] bytes (checked by the
/// caller), the result exactly `decoded_len`.
pub fn inverse(
    codec: Codec,
    param: u32,
    geometry: Geometry,
    t: &[u8],
    decoded_len: usize,
) -> Result<Vec<u8>, String> {
    let expected = transformed_len(codec, param, geometry, decoded_len as u64)?;
    if t.len() as u64 != expected {
        return Err(format!(
            "transformed stream is {} bytes, expected {expected}",
            t.len()
        ));
    }
    Ok(match codec {
        Codec::Stored => t.to_vec(),
        Codec::Planes => from_planes(t, param as usize),
        Codec::IndexSteps => {
            let mut out = Vec::with_capacity(decoded_len);
            let mut at = 0u64;
            out.extend_from_slice(&0u32.to_le_bytes());
            for &step in t {
                at += step as u64;
                let v = u32::try_from(at)
                    .map_err(|_| format!("cluster index passes 2^32 at {at} clusters"))?;
                out.extend_from_slice(&v.to_le_bytes());
            }
            out
        }
        Codec::Clusters => {
            clusters_inverse(t, decoded_len / CLUSTER_BYTES, Quantum { dropped: param })
        }
        Codec::Radiance => return Err("needs the cluster index, clusters and emission".into()),
        Codec::Image => {
            let (channels, layered) = image_param(param).expect("checked by transformed_len");
            bytes_of(&image_inverse(t, channels, layered, geometry))
        }
    })
}

fn words_of(bytes: &[u8]) -> Vec<u32> {
    bytes
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes(c.try_into().expect("chunks of 4")))
        .collect()
}

fn bytes_of(words: &[u32]) -> Vec<u8> {
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}

/// Byte `k` of every `w`-byte word, then byte `k + 1`…: the exponents of floats side by
/// side, and their noisy low mantissa bytes apart from them.
fn to_planes(bytes: &[u8], w: usize) -> Vec<u8> {
    let n = bytes.len() / w;
    let mut out = vec![0u8; bytes.len()];
    for (i, word) in bytes.chunks_exact(w).enumerate() {
        for (k, &b) in word.iter().enumerate() {
            out[k * n + i] = b;
        }
    }
    out
}

fn from_planes(t: &[u8], w: usize) -> Vec<u8> {
    let n = t.len() / w;
    let mut out = vec![0u8; t.len()];
    for (i, word) in out.chunks_exact_mut(w).enumerate() {
        for (k, b) in word.iter_mut().enumerate() {
            *b = t[k * n + i];
        }
    }
    out
}

/// Byte planes of 32-bit words.
fn planes_of_words(words: &[u32], out: &mut Vec<u8>) {
    for k in 0..4 {
        out.extend(words.iter().map(|w| (w >> (8 * k)) as u8));
    }
}

fn words_of_planes(t: &[u8], n: usize) -> Vec<u32> {
    (0..n)
        .map(|i| (0..4).fold(0u32, |w, k| w | (t[k * n + i] as u32) << (8 * k)))
        .collect()
}

/// An integer ordering of floats' bit patterns: `a < b` as floats (apart from NaNs and
/// −0 < +0) exactly when `ordered(a) < ordered(b)`, so that nearby values of either sign
/// have nearby codes and differences are small.
fn ordered(bits: u32) -> u32 {
    if bits >> 31 == 1 {
        !bits
    } else {
        bits | 0x8000_0000
    }
}

fn unordered(code: u32) -> u32 {
    if code >> 31 == 1 {
        code & 0x7fff_ffff
    } else {
        !code
    }
}

/// Small differences of either sign as small unsigned numbers (0, −1, 1, −2 → 0, 1, 2, 3),
/// so the high byte planes of residuals are zero.
fn zigzag(d: u32) -> u32 {
    let d = d as i32;
    ((d << 1) ^ (d >> 31)) as u32
}

fn unzigzag(z: u32) -> u32 {
    (z >> 1) ^ (z & 1).wrapping_neg()
}

fn index_steps(bytes: &[u8]) -> Option<Vec<u8>> {
    if bytes.len() < 4 || !bytes.len().is_multiple_of(4) {
        return None;
    }
    let index = words_of(bytes);
    if index[0] != 0 {
        return None;
    }
    index
        .windows(2)
        .map(|w| w[1].checked_sub(w[0]).and_then(|s| u8::try_from(s).ok()))
        .collect()
}

/// What the cluster codec predicts a cluster's values from: the ratios between
/// channels and between radiance and irradiance of the clusters before it, which light
/// colour and material make nearly constant over neighbouring clusters.
struct ClusterPredictor {
    /// I_g / I_r and I_b / I_g of the last cluster where they were finite.
    irradiance_ratio: [f32; 2],
    /// R_c / I_c per channel, likewise.
    radiance_ratio: [f32; 3],
}

impl ClusterPredictor {
    fn new() -> Self {
        Self {
            irradiance_ratio: [1.0; 2],
            radiance_ratio: [0.0; 3],
        }
    }

    /// The prediction of irradiance channel `c` (1 or 2) from channel `c − 1`.
    fn irradiance(&self, c: usize, previous_channel: f32) -> f32 {
        previous_channel * self.irradiance_ratio[c - 1]
    }

    /// Invariant-backed: a cluster of one sample has min = max = its luminance, and any
    /// cluster's mean luminance lies in [min, max].
    fn min(irradiance: [f32; 3], n_samples: u32) -> f32 {
        piaf_format::luminance(irradiance) / n_samples.max(1) as f32
    }

    fn radiance(&self, c: usize, irradiance: f32) -> f32 {
        irradiance * self.radiance_ratio[c]
    }

    fn update(&mut self, irradiance: [f32; 3], radiance: [f32; 3]) {
        for c in 1..3 {
            let r = irradiance[c] / irradiance[c - 1];
            if r.is_finite() {
                self.irradiance_ratio[c - 1] = r;
            }
        }
        for c in 0..3 {
            let r = radiance[c] / irradiance[c];
            if r.is_finite() {
                self.radiance_ratio[c] = r;
            }
        }
    }
}

/// The ordered codes of floats whose low `dropped` mantissa bits are zero (rounded
/// clusters, `Precision::F16`: 13), without those bits, so that residuals count in steps
/// of the precision kept. `dropped` = 0 is [`ordered`] itself.
#[derive(Debug, Clone, Copy)]
struct Quantum {
    dropped: u32,
}

impl Quantum {
    fn mask(self) -> u32 {
        u32::MAX >> self.dropped
    }

    fn sign(self) -> u32 {
        1 << (31 - self.dropped)
    }

    fn ord(self, bits: u32) -> u32 {
        let m = bits >> self.dropped;
        if m & self.sign() != 0 {
            !m & self.mask()
        } else {
            m | self.sign()
        }
    }

    fn unord(self, code: u32) -> u32 {
        let code = code & self.mask();
        if code & self.sign() != 0 {
            (code & !self.sign()) << self.dropped
        } else {
            (!code & self.mask()) << self.dropped
        }
    }

    /// Whether `bits` is representable: its dropped bits are zero.
    fn holds(self, bits: u32) -> bool {
        bits & !(u32::MAX << self.dropped) == 0
    }

    /// The code of a prediction: rounded like the values (any deterministic code is a
    /// valid prediction; 0 where the prediction is not finite).
    fn predicted(self, x: f32) -> u32 {
        let x = if x.is_finite() { x } else { 0.0 };
        let bits = crate::lossy::round_dropping(x, self.dropped).to_bits();
        self.ord(bits & (u32::MAX << self.dropped))
    }

    /// The residual of `value` (f32 bits) from a predicted code.
    fn residual(self, value: u32, predicted: u32) -> u32 {
        zigzag(self.ord(value).wrapping_sub(predicted))
    }

    fn unresidual(self, r: u32, predicted: u32) -> u32 {
        self.unord(predicted.wrapping_add(unzigzag(r)))
    }
}

/// The clusters' fields as separate streams, each value coded as its residual from a
/// prediction ([`ClusterPredictor`]) on the ordered codes: outlier bits packed 8 to a
/// byte; the counts; the irradiance (red as it is, green from red, blue from green);
/// the lower luminance bound from the mean luminance, the upper from the lower; the
/// radiance from the irradiance. All but the bits as byte planes.
fn clusters_forward(bytes: &[u8], q: Quantum) -> Option<Vec<u8>> {
    let words = words_of(bytes);
    let representable = words
        .chunks_exact(9)
        .all(|w| w[..8].iter().all(|&b| q.holds(b)));
    if !representable {
        return None;
    }
    let n = bytes.len() / CLUSTER_BYTES;
    let f = |i: usize, k: usize| words[i * 9 + k];
    let float = |i: usize, k: usize| f32::from_bits(f(i, k));
    let mut out = Vec::with_capacity(bytes.len() + n.div_ceil(8));
    let mut flags = vec![0u8; n.div_ceil(8)];
    for i in 0..n {
        flags[i / 8] |= ((f(i, 8) >> 31) as u8) << (i % 8);
    }
    out.extend_from_slice(&flags);
    let counts: Vec<u32> = (0..n).map(|i| f(i, 8) & 0x7fff_ffff).collect();
    let mut irradiance = vec![0u32; 3 * n];
    let mut bounds = vec![0u32; 2 * n];
    let mut radiance = vec![0u32; 3 * n];
    let mut p = ClusterPredictor::new();
    for i in 0..n {
        let ir = [float(i, 3), float(i, 4), float(i, 5)];
        let r = [float(i, 0), float(i, 1), float(i, 2)];
        irradiance[i] = q.ord(f(i, 3));
        for c in 1..3 {
            irradiance[c * n + i] =
                q.residual(f(i, 3 + c), q.predicted(p.irradiance(c, ir[c - 1])));
        }
        bounds[2 * i] = q.residual(f(i, 6), q.predicted(ClusterPredictor::min(ir, counts[i])));
        bounds[2 * i + 1] = q.residual(f(i, 7), q.ord(f(i, 6)));
        for c in 0..3 {
            radiance[c * n + i] = q.residual(f(i, c), q.predicted(p.radiance(c, ir[c])));
        }
        p.update(ir, r);
    }
    for stream in [&counts, &irradiance, &bounds, &radiance] {
        planes_of_words(stream, &mut out);
    }
    Some(out)
}

fn clusters_inverse(t: &[u8], n: usize, q: Quantum) -> Vec<u8> {
    let (flags, rest) = t.split_at(n.div_ceil(8));
    let (counts, rest) = rest.split_at(4 * n);
    let (irradiance, rest) = rest.split_at(12 * n);
    let (bounds, radiance) = rest.split_at(8 * n);
    let counts = words_of_planes(counts, n);
    let irradiance = words_of_planes(irradiance, 3 * n);
    let bounds = words_of_planes(bounds, 2 * n);
    let radiance = words_of_planes(radiance, 3 * n);
    let mut words = vec![0u32; 9 * n];
    let mut p = ClusterPredictor::new();
    for i in 0..n {
        let w = &mut words[i * 9..i * 9 + 9];
        let flag = (flags[i / 8] >> (i % 8)) as u32 & 1;
        w[8] = counts[i] & 0x7fff_ffff | flag << 31;
        w[3] = q.unord(irradiance[i]);
        for c in 1..3 {
            let previous = f32::from_bits(w[3 + c - 1]);
            w[3 + c] = q.unresidual(
                irradiance[c * n + i],
                q.predicted(p.irradiance(c, previous)),
            );
        }
        let ir = [
            f32::from_bits(w[3]),
            f32::from_bits(w[4]),
            f32::from_bits(w[5]),
        ];
        let min = ClusterPredictor::min(ir, w[8] & 0x7fff_ffff);
        w[6] = q.unresidual(bounds[2 * i], q.predicted(min));
        w[7] = q.unresidual(bounds[2 * i + 1], q.ord(w[6]));
        for c in 0..3 {
            w[c] = q.unresidual(radiance[c * n + i], q.predicted(p.radiance(c, ir[c])));
        }
        let r = [
            f32::from_bits(w[0]),
            f32::from_bits(w[1]),
            f32::from_bits(w[2]),
        ];
        p.update(ir, r);
    }
    bytes_of(&words)
}

/// LOCO-I's median predictor (JPEG-LS) on ordered codes: the left neighbour a, the upper
/// b, the upper-left c; min(a, b) or max(a, b) at an edge, else a + b − c.
fn med(a: u32, b: u32, c: u32) -> u32 {
    if c >= a.max(b) {
        a.min(b)
    } else if c <= a.min(b) {
        a.max(b)
    } else {
        a.wrapping_add(b).wrapping_sub(c)
    }
}

/// The prediction of pixel (x, y) of one channel plane from codes already known.
fn predict(plane: &[u32], width: usize, x: usize, y: usize) -> u32 {
    let at = |x: usize, y: usize| plane[y * width + x];
    match (x, y) {
        (0, 0) => ordered(0),
        (_, 0) => at(x - 1, 0),
        (0, _) => at(0, y - 1),
        _ => med(at(x - 1, y), at(x, y - 1), at(x - 1, y - 1)),
    }
}

/// The image codec's parameter: the channels (1 or 3) in the low byte; bit 8 set when
/// every image after the first is predicted from the same pixel of the image before it
/// (the layers of `TEXTURE`, which mostly see the same surface) instead of its neighbours.
fn image_param(param: u32) -> Option<(usize, bool)> {
    let channels = (param & 0xff) as usize;
    (matches!(channels, 1 | 3) && param & !0x1ff == 0).then_some((channels, param & 0x100 != 0))
}

/// The image codec's parameter for `channels`, `layered` as [`image_param`] reads it.
pub fn image_codec_param(channels: u32, layered: bool) -> u32 {
    channels | if layered { 0x100 } else { 0 }
}

/// Images of interleaved channels (`[f32; 3]` per pixel, or f32), one after another (the
/// layers of `TEXTURE`): each channel plane's residuals from [`predict`] (or from the
/// image before, `layered`), as byte planes.
fn image_forward(
    words: &[u32],
    channels: usize,
    layered: bool,
    g: Geometry,
    n_words: usize,
) -> Vec<u8> {
    let plane_len = g.width * g.height;
    let images = n_words / (channels * plane_len);
    let mut residuals = Vec::with_capacity(n_words);
    let mut plane = vec![0u32; plane_len];
    for image in 0..images {
        let base = image * plane_len * channels;
        for c in 0..channels {
            for (p, code) in plane.iter_mut().enumerate() {
                *code = ordered(words[base + p * channels + c]);
            }
            for y in 0..g.height {
                for x in 0..g.width {
                    let p = y * g.width + x;
                    let predicted = if layered && image > 0 {
                        ordered(words[base - plane_len * channels + p * channels + c])
                    } else {
                        predict(&plane, g.width, x, y)
                    };
                    residuals.push(zigzag(plane[p].wrapping_sub(predicted)));
                }
            }
        }
    }
    let mut out = Vec::with_capacity(4 * n_words);
    planes_of_words(&residuals, &mut out);
    out
}

fn image_inverse(t: &[u8], channels: usize, layered: bool, g: Geometry) -> Vec<u32> {
    let n_words = t.len() / 4;
    let plane_len = g.width * g.height;
    let images = n_words / (channels * plane_len);
    let residuals = words_of_planes(t, n_words);
    let mut words = vec![0u32; n_words];
    let mut plane = vec![0u32; plane_len];
    let mut r = residuals.iter();
    for image in 0..images {
        let base = image * plane_len * channels;
        for c in 0..channels {
            for y in 0..g.height {
                for x in 0..g.width {
                    let d = *r.next().expect("as many residuals as pixels");
                    let p = y * g.width + x;
                    let predicted = if layered && image > 0 {
                        ordered(words[base - plane_len * channels + p * channels + c])
                    } else {
                        predict(&plane, g.width, x, y)
                    };
                    plane[p] = predicted.wrapping_add(unzigzag(d));
                }
            }
            for (p, &code) in plane.iter().enumerate() {
                words[base + p * channels + c] = unordered(code);
            }
        }
    }
    words
}

/// The sections `RADIANCE` is predicted from, decoded before it.
#[derive(Debug, Clone, Copy)]
pub struct Earlier<'a> {
    pub cluster_index: &'a [u8],
    pub clusters: &'a [u8],
    pub emission: &'a [u8],
}

/// The prediction of every pixel's path-traced radiance: its emission plus the sum of
/// its clusters' radiance over every layer divided by its samples (the count of its
/// layer-0 clusters; invariant 4), in f32, in cluster order. The tracer divides f64 sums,
/// so this misses by a few units in the last place where the capture is exact, and by
/// the rounding where the clusters were rounded. A damaged index gives clamped slices
/// (wrong predictions, never a panic); `None` when the sections do not fit `pixels`.
fn predicted_radiance(pixels: usize, e: &Earlier<'_>) -> Option<Vec<[f32; 3]>> {
    let index = words_of(e.cluster_index);
    let clusters = words_of(e.clusters);
    let emission = words_of(e.emission);
    let n_clusters = clusters.len() / 9;
    if pixels == 0
        || index.is_empty()
        || !(index.len() - 1).is_multiple_of(pixels)
        || emission.len() != 3 * pixels
        || clusters.len() != 9 * n_clusters
    {
        return None;
    }
    let layers = (index.len() - 1) / pixels;
    let range = |i: usize| {
        let start = (index[i] as usize).min(n_clusters);
        start..(index[i + 1] as usize).clamp(start, n_clusters)
    };
    Some(
        (0..pixels)
            .map(|p| {
                let mut sum = [0f32; 3];
                let mut samples = 0u64;
                for layer in 0..layers {
                    for k in range(layer * pixels + p) {
                        for (c, s) in sum.iter_mut().enumerate() {
                            *s += f32::from_bits(clusters[9 * k + c]);
                        }
                        if layer == 0 {
                            samples += (clusters[9 * k + 8] & 0x7fff_ffff) as u64;
                        }
                    }
                }
                let e = |c: usize| f32::from_bits(emission[3 * p + c]);
                if samples == 0 {
                    [e(0), e(1), e(2)]
                } else {
                    let n = samples as f32;
                    [e(0) + sum[0] / n, e(1) + sum[1] / n, e(2) + sum[2] / n]
                }
            })
            .collect(),
    )
}

/// `RADIANCE` as its residuals from [`predicted_radiance`] (red of every pixel, then
/// green, then blue) as byte planes.
pub fn radiance_forward(bytes: &[u8], earlier: &Earlier<'_>) -> Option<Vec<u8>> {
    let pixels = bytes.len() / 12;
    if !bytes.len().is_multiple_of(12) {
        return None;
    }
    let predicted = predicted_radiance(pixels, earlier)?;
    let words = words_of(bytes);
    let residuals: Vec<u32> = (0..3)
        .flat_map(|c| {
            let (words, predicted) = (&words, &predicted);
            (0..pixels).map(move |p| {
                zigzag(ordered(words[3 * p + c]).wrapping_sub(finite_code(predicted[p][c])))
            })
        })
        .collect();
    let mut out = Vec::with_capacity(bytes.len());
    planes_of_words(&residuals, &mut out);
    Some(out)
}

/// Undoes [`radiance_forward`]; `t` is `decoded_len` bytes.
pub fn radiance_inverse(t: &[u8], earlier: &Earlier<'_>) -> Result<Vec<u8>, String> {
    let pixels = t.len() / 12;
    let predicted = predicted_radiance(pixels, earlier).ok_or_else(|| {
        "the cluster index, clusters and emission before it do not fit its pixels".to_string()
    })?;
    let residuals = words_of_planes(t, 3 * pixels);
    let mut words = vec![0u32; 3 * pixels];
    for c in 0..3 {
        for p in 0..pixels {
            let code =
                finite_code(predicted[p][c]).wrapping_add(unzigzag(residuals[c * pixels + p]));
            words[3 * p + c] = unordered(code);
        }
    }
    Ok(bytes_of(&words))
}

/// The ordered code of a prediction, +0's where it is not finite.
fn finite_code(x: f32) -> u32 {
    ordered(if x.is_finite() { x } else { 0.0 }.to_bits())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(codec: Codec, param: u32, g: Geometry, bytes: &[u8]) {
        let t = forward(codec, param, g, bytes).expect("codec applies");
        assert_eq!(
            t.len() as u64,
            transformed_len(codec, param, g, bytes.len() as u64).unwrap()
        );
        assert_eq!(inverse(codec, param, g, &t, bytes.len()).unwrap(), bytes);
    }

    fn floats(values: &[f32]) -> Vec<u8> {
        values.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    #[test]
    fn ordering_is_monotone_and_reversible() {
        let values = [f32::NEG_INFINITY, -2.0, -1e-30, -0.0, 0.0, 1e-40, 1.0, 3.5];
        for w in values.windows(2) {
            assert!(ordered(w[0].to_bits()) < ordered(w[1].to_bits()), "{w:?}");
        }
        for v in values {
            assert_eq!(unordered(ordered(v.to_bits())), v.to_bits());
        }
        for d in [0u32, 1, u32::MAX, 0x8000_0000, 12345] {
            assert_eq!(unzigzag(zigzag(d)), d);
        }
        assert_eq!(zigzag(u32::MAX), 1); // −1
        for dropped in [0, 13] {
            let q = Quantum { dropped };
            let mut previous = None;
            for v in [-3.5f32, -1.0, -0.0, 0.0, 0.5, 1.0, 7.0e10] {
                let bits = crate::lossy::round_dropping(v, dropped).to_bits();
                assert!(q.holds(bits));
                let code = q.ord(bits);
                assert_eq!(q.unord(code), bits, "{v} with {dropped} bits dropped");
                assert!(previous.is_none_or(|p| p < code));
                previous = Some(code);
            }
        }
    }

    #[test]
    fn every_codec_round_trips() {
        let g = Geometry {
            width: 3,
            height: 2,
        };
        let image: Vec<f32> = (0..18).map(|i| (i as f32 * 0.37).sin() * 5.0).collect();
        round_trip(Codec::Image, 3, g, &floats(&image));
        round_trip(Codec::Image, 0x103, g, &floats(&image[..18]));
        round_trip(Codec::Image, 0x101, g, &floats(&image));
        round_trip(Codec::Image, 1, g, &floats(&image));
        round_trip(Codec::Planes, 4, g, &floats(&image));
        round_trip(Codec::Planes, 8, g, &floats(&image[..16]));
        round_trip(Codec::Stored, 0, g, b"abc");
        let index: Vec<u8> = [0u32, 2, 2, 5, 260]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        round_trip(Codec::IndexSteps, 0, g, &index);
        let data = piaf_format::random_capture(4, 3, 3, 8, 16, 5);
        round_trip(Codec::Clusters, 0, g, &cluster_bytes(&data));
        // Clusters with 13 low mantissa bits zero, as `Precision::F16` leaves them.
        assert!(forward(Codec::Clusters, 13, g, &cluster_bytes(&data)).is_none());
        let mut rounded = data.clone();
        crate::lossy::round_clusters(&mut rounded);
        round_trip(Codec::Clusters, 13, g, &cluster_bytes(&rounded));
        round_trip(Codec::Clusters, 0, g, &cluster_bytes(&rounded));
    }

    fn cluster_bytes(data: &piaf_format::CaptureData) -> Vec<u8> {
        data.clusters
            .iter()
            .flat_map(|c| {
                let mut b = Vec::with_capacity(36);
                for v in c
                    .radiance
                    .iter()
                    .chain(&c.irradiance)
                    .chain([&c.min, &c.max])
                {
                    b.extend_from_slice(&v.to_le_bytes());
                }
                b.extend_from_slice(&c.count_and_flag().to_le_bytes());
                b
            })
            .collect()
    }

    #[test]
    fn radiance_round_trips_from_the_sections_before_it() {
        let data = piaf_format::random_capture(5, 4, 3, 8, 16, 6);
        let index: Vec<u8> = data
            .cluster_index
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let clusters = cluster_bytes(&data);
        let emission = floats(&data.emission.concat());
        let earlier = Earlier {
            cluster_index: &index,
            clusters: &clusters,
            emission: &emission,
        };
        let radiance = floats(&data.radiance.concat());
        let t = radiance_forward(&radiance, &earlier).unwrap();
        assert_eq!(radiance_inverse(&t, &earlier).unwrap(), radiance);
        // random_capture's radiance is emission + the clusters' over spp, as a tracer's.
        assert!(t[2 * 60..].iter().all(|&b| b == 0), "high planes are zero");
        let short = Earlier {
            emission: &emission[..12],
            ..earlier
        };
        assert!(radiance_forward(&radiance, &short).is_none());
        assert!(radiance_inverse(&t, &short).is_err());
    }

    #[test]
    fn a_decreasing_or_large_step_is_not_index_steps() {
        let g = Geometry {
            width: 1,
            height: 1,
        };
        let index = |v: &[u32]| -> Vec<u8> { v.iter().flat_map(|v| v.to_le_bytes()).collect() };
        assert!(forward(Codec::IndexSteps, 0, g, &index(&[0, 3, 2])).is_none());
        assert!(forward(Codec::IndexSteps, 0, g, &index(&[0, 256])).is_none());
        assert!(forward(Codec::IndexSteps, 0, g, &index(&[1, 2])).is_none());
    }

    #[test]
    fn wrong_lengths_are_errors() {
        let g = Geometry {
            width: 2,
            height: 2,
        };
        assert!(inverse(Codec::Clusters, 0, g, &[0; 10], 36).is_err());
        assert!(inverse(Codec::Image, 3, g, &[0; 48], 40).is_err());
        assert!(inverse(Codec::Planes, 3, g, &[0; 6], 6).is_err());
        assert!(inverse(Codec::IndexSteps, 0, g, &[0; 1], 3).is_err());
    }
}
