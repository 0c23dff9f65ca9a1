//! The C_N-steerable kernel basis that e2cnn builds for ReF's `R2Conv` layers, constructed from
//! first principles so that ReF can be trained in the steerable subspace (filter = basis
//! coefficients x basis) without an e2cnn checkpoint. ReF uses C8; C4 and C16 are the paper's
//! group-order ablation.
//!
//! It reproduces `R2Conv(in_type, out_type, kernel_size, padding=d, dilation=d)` on
//! `gspaces.Rot2dOnR2(N)` with e2cnn's defaults (`basisexpansion='blocks'`, `sigma`,
//! `frequencies_cutoff`, `rings` and `maximum_offset` all `None`): the buffer
//! `_basisexpansion.block_expansion_('irrep_0' | 'regular', 'regular').sampled_basis`, in the
//! same element order, signs and normalisation, and the layer's `bias_expansion`.
//!
//! The stages, in the order they run:
//! 1. group: the irreps of C_N ([`Cyclic::irrep`]) and the regular representation with its
//!    change of basis `Q` ([`Cyclic::regular_change_of_basis`]):
//!    `rho_reg(g) = Q (+)_k psi_k(g) Q^T`.
//! 2. parameters ([`BasisParams::e2cnn_default`]): rings at `0, d, 2d, ...`, Gaussian ring
//!    widths, and the per-ring frequency cut-off (these depend on the dilation, not on N).
//! 3. harmonics: for each (input irrep, output irrep) pair, the angular solutions of the kernel
//!    constraint, `cos / sin(mu * phi + gamma)` blocks with `mu = k + N t` (aliased frequencies).
//! 4. steerable basis: radial ring (outer) x irrep pair (input irrep outer, output irrep inner) x
//!    harmonic (inner), band-limited per ring, each element mapped to the field basis with
//!    `Q_out . block . Q_in^T`.
//! 5. sampling: on the dilated grid, then each element normalised to a squared Frobenius norm
//!    equal to its output irrep's size, and elements that vanish on the grid dropped.
//!
//! Conventions: a layer's basis is `[n, o, i, taps]` (row-major), `o` the output field size (N),
//! `i` the input field size (1 trivial, N regular), tap `p = ky * kernel + kx` (row `ky` from
//! the top). Grid point `(ky, kx)` sits at `x = (kx - c) * d` (right), `y = (c - ky) * d` (up),
//! `c = (kernel - 1) / 2`, and angles are counter-clockwise from `+x`. Channel `r` of a regular
//! field is orientation `r` (rotation by `r * 360 / N` degrees), so the kernel constraint
//! `K(g x) = rho_out(g) K(x) rho_in(g)^-1` reads `K(R_g x)[a][b] = K(x)[a - g][b - g]` (mod N).
//! Coefficients are laid out as e2cnn's `weights`: `coef[(fo * n_in + fi) * n + d]`, and
//! [`Basis::expand`] turns them into an OIHW filter with [`crate::refnet::expand_filter`].

use std::f64::consts::{FRAC_PI_2, PI};

use crate::refnet::expand_filter;

/// Points closer to the origin than this have no angle (e2cnn's `radii < 1e-9`).
const ORIGIN_RADIUS: f64 = 1e-9;
/// Elements whose normalised squared norm on the grid is at most this are dropped (e2cnn).
const DROP_NORM_SQ: f64 = 1e-2;

// ---------------------------------------------------------------------------------------------
// 1. group

/// The cyclic group C_N of the plane's rotations by multiples of `360 / N` degrees (e2cnn's
/// `cyclic_group(N)`), `N = order`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Cyclic {
    /// `N`, at least 2.
    pub order: usize,
}

impl Cyclic {
    /// ReF's group.
    pub const C8: Cyclic = Cyclic { order: 8 };

    /// C_N.
    ///
    /// # Panics
    /// If `order` is below 2.
    pub fn new(order: usize) -> Cyclic {
        assert!(order >= 2, "the cyclic group's order {order} must be at least 2");
        Cyclic { order }
    }

    /// Frequencies of the real irreps, in e2cnn's order (`0 ..= N / 2`); the regular
    /// representation holds each once.
    pub fn irreps(self) -> Vec<usize> {
        (0..=self.order / 2).collect()
    }

    /// Size of the irrep with frequency `k`: 1 for `k = 0` and (N even) `k = N / 2`, else 2.
    pub fn irrep_size(self, k: usize) -> usize {
        if k == 0 || 2 * k == self.order { 1 } else { 2 }
    }

    /// The irrep with frequency `k` evaluated at element `g` (rotation by `g * 360 / N`
    /// degrees), as a 2x2 array of which the top-left `irrep_size(k)` square is used: the
    /// rotation matrix `psi(k * theta) = [[cos, -sin], [sin, cos]]` for 2-D irreps, `[[1]]` for
    /// `k = 0` and `[[cos(k theta)]] = [[(-1)^g]]` for `k = N / 2`.
    pub fn irrep(self, k: usize, g: usize) -> [[f64; 2]; 2] {
        let theta = (k as f64) * (g as f64) * 2.0 * PI / self.order as f64;
        match self.irrep_size(k) {
            1 if k == 0 => [[1.0, 0.0], [0.0, 0.0]],
            1 => [[theta.cos(), 0.0], [0.0, 0.0]],
            _ => [[theta.cos(), -theta.sin()], [theta.sin(), theta.cos()]],
        }
    }

    /// The regular representation at element `g`: the `N x N` permutation matrix with
    /// `rho[j][i] = 1` where `j = g + i (mod N)` (orientation channel `i` moves to `i + g`).
    pub fn regular(self, g: usize) -> Vec<Vec<f64>> {
        let n = self.order;
        (0..n).map(|j| (0..n).map(|i| if j == (g + i) % n { 1.0 } else { 0.0 }).collect()).collect()
    }

    /// The orthogonal change of basis `Q` of the regular representation (e2cnn's
    /// `regular_repr.change_of_basis`): `regular(g) = Q . diag(psi_0, ..., psi_{N/2})(g) . Q^T`.
    /// Row `g` is `(D(g) v)^T / sqrt(N)` where `D` is the direct sum of the irreps and `v`
    /// holds `sqrt(size)` at the first entry of each irrep's block.
    pub fn regular_change_of_basis(self) -> Vec<Vec<f64>> {
        let n = self.order;
        let mut q = vec![vec![0.0; n]; n];
        for (g, row) in q.iter_mut().enumerate() {
            let mut col = 0;
            for k in self.irreps() {
                let (s, m) = (self.irrep_size(k), self.irrep(k, g));
                let v0 = (s as f64).sqrt();
                for (u, entry) in row[col..col + s].iter_mut().enumerate() {
                    *entry = m[u][0] * v0 / (n as f64).sqrt();
                }
                col += s;
            }
        }
        q
    }
}

/// The type of a feature field of C_N.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FieldType {
    /// A scalar (e2cnn's `trivial_repr`, `irrep_0`): one channel, unchanged by rotations.
    Trivial,
    /// e2cnn's `regular_repr`: N orientation channels, cyclically shifted by rotations.
    Regular,
}

impl FieldType {
    /// Channels per field.
    pub fn size(self, group: Cyclic) -> usize {
        match self {
            FieldType::Trivial => 1,
            FieldType::Regular => group.order,
        }
    }

    /// e2cnn's name of the representation (as in `block_expansion_('irrep_0', 'regular')`).
    pub fn e2cnn_name(self) -> &'static str {
        match self {
            FieldType::Trivial => "irrep_0",
            FieldType::Regular => "regular",
        }
    }

    /// The representation at element `g`.
    pub fn rho(self, group: Cyclic, g: usize) -> Vec<Vec<f64>> {
        match self {
            FieldType::Trivial => vec![vec![1.0]],
            FieldType::Regular => group.regular(g),
        }
    }

    /// Frequencies of the irreps the representation decomposes into, in order.
    fn irreps(self, group: Cyclic) -> Vec<usize> {
        match self {
            FieldType::Trivial => vec![0],
            FieldType::Regular => group.irreps(),
        }
    }

    /// The change of basis `Q` (size x size, row-major), from the irreps to the field channels.
    fn change_of_basis(self, group: Cyclic) -> Vec<Vec<f64>> {
        match self {
            FieldType::Trivial => vec![vec![1.0]],
            FieldType::Regular => group.regular_change_of_basis(),
        }
    }
}
// ---------------------------------------------------------------------------------------------
// 2. parameters

/// How the analytic basis is built and band-limited (e2cnn's `compute_basis_params`).
#[derive(Debug, Clone, PartialEq)]
pub struct BasisParams {
    /// Filter size in taps (square).
    pub kernel: usize,
    /// Spacing between taps, in pixels.
    pub dilation: usize,
    /// Radii of the Gaussian rings, in pixels.
    pub rings_px: Vec<f64>,
    /// Width of each ring, in pixels.
    pub sigma_px: Vec<f64>,
    /// Highest absolute angular frequency allowed on each ring.
    pub max_frequency_per_ring: Vec<i32>,
    /// Highest absolute frequency of any harmonic (the maximum over the rings).
    pub max_frequency: i32,
}

impl BasisParams {
    /// e2cnn's defaults for `R2Conv(kernel_size=kernel, dilation=dilation)`:
    /// `ceil(kernel / 2)` rings at `0, d, 2d, ...`; widths 0.6 px (0.4 px for the outermost
    /// ring, 0.005 px for the ring at the origin); frequency cut-off "`-1`" (`_manual_fco1`
    /// with `max_radius = kernel // 2`, which is *not* scaled by the dilation): 0 at the
    /// origin, and `min(2r, 2)` at `r = max_radius`, else `min(2r, 2r - (r + 1) mod 2)`. For
    /// 3x3 kernels that is 2, 3 and 7 at dilations 1, 2 and 4.
    ///
    /// # Panics
    /// If `kernel` or `dilation` is 0.
    pub fn e2cnn_default(kernel: usize, dilation: usize) -> BasisParams {
        assert!(kernel > 0 && dilation > 0, "kernel {kernel} and dilation {dilation} must be positive");
        let n_rings = kernel.div_ceil(2);
        // torch.linspace(0, (kernel - 1) // 2, n_rings) steps by exactly 1 here.
        let rings_px: Vec<f64> = (0..n_rings).map(|i| (i * dilation) as f64).collect();
        let mut sigma_px = vec![0.6; n_rings];
        sigma_px[n_rings - 1] = 0.4;
        for (s, &r) in sigma_px.iter_mut().zip(&rings_px) {
            if r == 0.0 {
                *s = 0.005;
            }
        }
        let max_radius = (kernel / 2) as f64;
        let cutoff = |r: f64| -> f64 {
            if r == 0.0 {
                0.0
            } else if r == max_radius {
                (2.0 * r).min(2.0)
            } else {
                (2.0 * r).min(2.0 * r - (r + 1.0).rem_euclid(2.0))
            }
        };
        let per_ring: Vec<f64> = rings_px.iter().map(|&r| cutoff(r)).collect();
        let max_frequency = per_ring.iter().copied().fold(0.0, f64::max) as i32;
        // The filter keeps |frequency| <= cutoff(radius); frequencies are integers.
        let max_frequency_per_ring = per_ring.iter().map(|&f| f.floor() as i32).collect();
        BasisParams { kernel, dilation, rings_px, sigma_px, max_frequency_per_ring, max_frequency }
    }

    /// The grid points `(x, y)` in pixels, tap order `p = ky * kernel + kx` (e2cnn's
    /// `get_grid_coords`: `x` right, `y` up, origin at the centre of the dilated kernel).
    pub fn grid_points(&self) -> Vec<[f64; 2]> {
        let origin = (self.dilation * (self.kernel - 1) + 1) as f64 / 2.0 - 0.5;
        let mut points = Vec::with_capacity(self.kernel * self.kernel);
        for ky in 0..self.kernel {
            for kx in 0..self.kernel {
                points.push([(kx * self.dilation) as f64 - origin, origin - (ky * self.dilation) as f64]);
            }
        }
        points
    }
}

// ---------------------------------------------------------------------------------------------
// 3. harmonics

/// One angular solution of the kernel constraint between two irreps (e2cnn's
/// `R2DiscreteRotationsSolution` element): a block `out_size x in_size` of
/// `cos / sin(frequency * phi + gamma)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Harmonic {
    /// Frequency of the input irrep.
    pub in_irrep: usize,
    /// Frequency of the output irrep.
    pub out_irrep: usize,
    /// Size of the input irrep (1 or 2).
    pub in_size: usize,
    /// Size of the output irrep (1 or 2).
    pub out_size: usize,
    /// Angular frequency `mu = k + N t` (may be negative).
    pub frequency: i32,
    /// Phase, 0 or pi / 2.
    pub gamma: f64,
    /// For 2x2 blocks: 0 for `psi(x)`, 1 for `psi(x) . diag(1, -1)`.
    pub s: Option<u8>,
    /// The alias offset `t`.
    pub offset: i32,
}

/// The offsets `t` with `|k + N t| <= max_frequency` (and `k + N t >= 0` if `non_negative`),
/// ascending (e2cnn's `offset_iterator` with `maximum_offset = None`).
fn offsets(group: Cyclic, k: i32, max_frequency: i32, non_negative: bool) -> std::ops::RangeInclusive<i32> {
    let n = group.order as f64;
    let min_frequency = if non_negative { 0 } else { -max_frequency };
    let lo = ((min_frequency - k) as f64 / n).ceil() as i32;
    let hi = ((max_frequency - k) as f64 / n).floor() as i32;
    lo..=hi
}

/// All harmonics between input irrep `n` and output irrep `m` up to `max_frequency`, in e2cnn's
/// order: `gamma` in (0, pi/2) outermost, then `s` in (0, 1) for 2x2 blocks, then the offset.
fn harmonics(group: Cyclic, n: usize, m: usize, max_frequency: i32) -> Vec<Harmonic> {
    let (ni, mi) = (n as i32, m as i32);
    let (in_size, out_size) = (group.irrep_size(n), group.irrep_size(m));
    let mut out = Vec::new();
    let mut push = |frequency: i32, gamma: f64, s: Option<u8>, offset: i32| {
        out.push(Harmonic { in_irrep: n, out_irrep: m, in_size, out_size, frequency, gamma, s, offset });
    };
    let step = group.order as i32;
    for gamma in [0.0, FRAC_PI_2] {
        match (in_size, out_size) {
            (2, 2) => {
                for s in [0u8, 1] {
                    let k = if s == 0 { mi - ni } else { mi + ni };
                    for t in offsets(group, k, max_frequency, false) {
                        push(k + t * step, gamma, Some(s), t);
                    }
                }
            }
            (1, 1) => {
                let k = mi - ni;
                for t in offsets(group, k, max_frequency, true) {
                    let mu = k + t * step;
                    // sin(0 * phi) vanishes everywhere: not a basis element.
                    if mu > 0 || gamma == 0.0 {
                        push(mu, gamma, None, t);
                    }
                }
            }
            _ => {
                let k = ni + mi;
                for t in offsets(group, k, max_frequency, false) {
                    push(k + t * step, gamma, None, t);
                }
            }
        }
    }
    out
}

impl Harmonic {
    /// The block at angle `phi` (`None` at the origin, where only frequency 0 survives), as
    /// `[row][col]` with `out_size` rows and `in_size` columns.
    fn sample(&self, phi: Option<f64>) -> [[f64; 2]; 2] {
        if phi.is_none() && self.frequency != 0 {
            return [[0.0; 2]; 2];
        }
        let x = self.frequency as f64 * phi.unwrap_or(0.0) + self.gamma;
        let (c, s) = (x.cos(), x.sin());
        match (self.out_size, self.in_size) {
            (2, 2) => {
                let f = if self.s == Some(1) { -1.0 } else { 1.0 };
                [[c, -f * s], [s, f * c]]
            }
            (1, 2) => [[c, s], [0.0, 0.0]],
            (2, 1) => [[c, 0.0], [s, 0.0]],
            _ => [[c, 0.0], [0.0, 0.0]],
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 4. steerable basis

/// One element of a layer's basis: a Gaussian ring times a harmonic, in the field basis.
#[derive(Debug, Clone, PartialEq)]
pub struct BasisElement {
    /// Ring radius, in pixels.
    pub radius_px: f64,
    /// Ring width, in pixels.
    pub sigma_px: f64,
    /// Position of the input irrep in the input field's decomposition (0 ..= N / 2).
    pub in_irrep_idx: usize,
    /// Position of the output irrep in the output field's decomposition.
    pub out_irrep_idx: usize,
    /// The angular part (irrep frequencies, angular frequency, phase).
    pub harmonic: Harmonic,
    /// The normalisation divisor applied to the analytic element (see [`Basis`]).
    pub norm: f64,
}

/// The sampled steerable basis of one block type of a layer.
#[derive(Debug, Clone, PartialEq)]
pub struct Basis {
    /// Number of basis elements (coefficients per pair of fields).
    pub n: usize,
    /// `[n, o, i, taps]`: elements, output field size, input field size, kernel taps.
    pub dims: [usize; 4],
    /// The sampled basis, row-major over `dims` (e2cnn's `sampled_basis`, as float32).
    pub data: Vec<f32>,
    /// What each element is, in order.
    pub elements: Vec<BasisElement>,
    /// The group, field types and parameters it was built for.
    pub group: Cyclic,
    pub input: FieldType,
    pub output: FieldType,
    pub params: BasisParams,
}

/// Frequency, offset and size of each irrep block of a field type.
fn blocks(group: Cyclic, t: FieldType) -> Vec<(usize, usize, usize)> {
    let mut off = 0;
    t.irreps(group)
        .into_iter()
        .map(|k| {
            let b = (k, off, group.irrep_size(k));
            off += group.irrep_size(k);
            b
        })
        .collect()
}

/// The analytic element (ring `radius`, `sigma`, harmonic between irrep blocks) at point `p`,
/// before normalisation: `exp(-(r - radius)^2 / (2 sigma^2)) . Q_out[:, out] H(phi) Q_in[:, in]^T`,
/// `[o][i]` flattened row-major.
fn analytic(q: (&[Vec<f64>], &[Vec<f64>]), e: (&BasisElement, usize, usize), p: [f64; 2]) -> Vec<f64> {
    let (q_in, q_out) = q;
    let (el, in_off, out_off) = e;
    let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
    let phi = if r < ORIGIN_RADIUS { None } else { Some(p[1].atan2(p[0])) };
    let d = el.radius_px - r;
    let radial = (-0.5 * d * d / (el.sigma_px * el.sigma_px)).exp();
    let h = el.harmonic.sample(phi);
    let (so, si) = (el.harmonic.out_size, el.harmonic.in_size);
    let (o, i) = (q_out.len(), q_in.len());
    let mut v = vec![0.0; o * i];
    for (a, qa) in q_out.iter().enumerate() {
        for (b, qb) in q_in.iter().enumerate() {
            let mut acc = 0.0;
            for (u, hu) in h.iter().enumerate().take(so) {
                for (w, huw) in hu.iter().enumerate().take(si) {
                    acc += qa[out_off + u] * huw * qb[in_off + w];
                }
            }
            v[a * i + b] = radial * acc;
        }
    }
    v
}

/// The basis of `R2Conv` kernels from `input` to `output` fields on `group` with e2cnn's
/// default parameters for this `kernel` size and `dilation`: e2cnn's
/// `block_expansion_((input, output)).sampled_basis`.
///
/// # Panics
/// If `kernel` or `dilation` is 0.
pub fn kernel_basis(group: Cyclic, input: FieldType, output: FieldType, kernel: usize, dilation: usize) -> Basis {
    let params = BasisParams::e2cnn_default(kernel, dilation);
    let (q_in, q_out) = (input.change_of_basis(group), output.change_of_basis(group));
    let (in_blocks, out_blocks) = (blocks(group, input), blocks(group, output));
    let points = params.grid_points();
    let (o, i, taps) = (output.size(group), input.size(group), points.len());

    let mut elements = Vec::new();
    let mut data = Vec::new();
    for (ring, (&radius_px, &sigma_px)) in params.rings_px.iter().zip(&params.sigma_px).enumerate() {
        let cutoff = params.max_frequency_per_ring[ring];
        for (in_irrep_idx, &(n, in_off, _)) in in_blocks.iter().enumerate() {
            for (out_irrep_idx, &(m, out_off, out_size)) in out_blocks.iter().enumerate() {
                for harmonic in harmonics(group, n, m, params.max_frequency) {
                    if harmonic.frequency.abs() > cutoff {
                        continue;
                    }
                    let mut el = BasisElement { radius_px, sigma_px, in_irrep_idx, out_irrep_idx, harmonic, norm: 1.0 };
                    // sampled[p][a * i + b] -> [a][b][p]
                    let mut sampled = vec![0.0; o * i * taps];
                    for (p, &pt) in points.iter().enumerate() {
                        let v = analytic((&q_in, &q_out), (&el, in_off, out_off), pt);
                        for (ab, x) in v.into_iter().enumerate() {
                            sampled[ab * taps + p] = x;
                        }
                    }
                    // e2cnn's normalize_basis: squared norm / size of the output irrep.
                    let sq: f64 = sampled.iter().map(|x| x * x).sum();
                    let mut var = sq / out_size as f64;
                    if var < 1e-15 {
                        var = 0.0;
                    }
                    let mut norm = var.sqrt();
                    if norm < 1e-6 || norm.is_nan() {
                        norm = 1.0;
                    }
                    sampled.iter_mut().for_each(|x| *x /= norm);
                    if sampled.iter().map(|x| x * x).sum::<f64>() <= DROP_NORM_SQ {
                        continue;
                    }
                    el.norm = norm;
                    data.extend(sampled.iter().map(|&x| x as f32));
                    elements.push(el);
                }
            }
        }
    }
    let n = elements.len();
    Basis { n, dims: [n, o, i, taps], data, elements, group, input, output, params }
}

/// The basis of ReF's layers: `input` fields (trivial RGB for the first layer, regular after
/// that) to regular fields (e2cnn's `block_expansion_('irrep_0' | 'regular', 'regular')`).
///
/// # Panics
/// If `kernel` or `dilation` is 0.
pub fn block_basis(group: Cyclic, input: FieldType, kernel: usize, dilation: usize) -> Basis {
    kernel_basis(group, input, FieldType::Regular, kernel, dilation)
}

impl Basis {
    /// Element `d`, output channel `a`, input channel `b`, tap `p`.
    pub fn get(&self, d: usize, a: usize, b: usize, p: usize) -> f32 {
        let [_, o, i, taps] = self.dims;
        self.data[((d * o + a) * i + b) * taps + p]
    }

    /// Number of coefficients for a layer of `n_out` x `n_in` fields (e2cnn's `weights`).
    pub fn coefficients(&self, n_out: usize, n_in: usize) -> usize {
        n_out * n_in * self.n
    }

    /// The OIHW filter (`n_out * o` x `n_in * i` x kernel x kernel, row-major) for coefficients
    /// laid out as e2cnn's `weights`; see [`expand_filter`].
    ///
    /// # Panics
    /// If `coef` holds fewer than [`Basis::coefficients`] values.
    pub fn expand(&self, coef: &[f32], n_out: usize, n_in: usize) -> Vec<f32> {
        assert!(
            coef.len() >= self.coefficients(n_out, n_in),
            "{} coefficients for {n_out} x {n_in} fields",
            coef.len()
        );
        expand_filter(coef, &self.data, self.dims, n_out, n_in)
    }

    /// The continuous, normalised basis at an arbitrary point `(x, y)` in pixels (same frame
    /// as [`BasisParams::grid_points`]), `[n][o][i]` flattened, in float64. At the grid points
    /// this is [`Basis::data`] before rounding to float32.
    pub fn evaluate(&self, p: [f64; 2]) -> Vec<f64> {
        let (q_in, q_out) = (self.input.change_of_basis(self.group), self.output.change_of_basis(self.group));
        let (in_blocks, out_blocks) = (blocks(self.group, self.input), blocks(self.group, self.output));
        let mut out = Vec::with_capacity(self.n * self.dims[1] * self.dims[2]);
        for el in &self.elements {
            let (in_off, out_off) = (in_blocks[el.in_irrep_idx].1, out_blocks[el.out_irrep_idx].1);
            let v = analytic((&q_in, &q_out), (el, in_off, out_off), p);
            out.extend(v.into_iter().map(|x| x / el.norm));
        }
        out
    }
}

/// e2cnn's `bias_expansion` for `n_fields` regular output fields of `group`:
/// `[N * n_fields, n_fields]` row-major, column `f` holding the trivial column of `Q`
/// (`1 / sqrt(N)`) on field `f`'s N channels, so that `expanded_bias = bias_expansion . bias`.
pub fn regular_bias_expansion(group: Cyclic, n_fields: usize) -> Vec<f32> {
    let q = group.regular_change_of_basis();
    let n = group.order;
    let mut m = vec![0.0f32; n * n_fields * n_fields];
    for f in 0..n_fields {
        for (r, row) in q.iter().enumerate() {
            m[(f * n + r) * n_fields + f] = row[0] as f32;
        }
    }
    m
}

/// The per-channel bias of regular output fields of `group`: field `f`'s bias times
/// `1 / sqrt(N)` on each of its N channels (`regular_bias_expansion(group, n) . bias`).
pub fn expand_regular_bias(group: Cyclic, bias: &[f32]) -> Vec<f32> {
    let q0 = group.regular_change_of_basis()[0][0] as f32;
    bias.iter().flat_map(|&b| std::iter::repeat_n(b * q0, group.order)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    type Mat = Vec<Vec<f64>>;

    /// The orders the tests cover: the paper's ablation (C4, C8, C16), an odd order and C2.
    const ORDERS: [usize; 5] = [2, 3, 4, 8, 16];

    fn mul(a: &Mat, b: &Mat) -> Mat {
        let (n, k, m) = (a.len(), b.len(), b[0].len());
        (0..n).map(|r| (0..m).map(|c| (0..k).map(|j| a[r][j] * b[j][c]).sum()).collect()).collect()
    }

    fn transpose(a: &Mat) -> Mat {
        (0..a[0].len()).map(|c| a.iter().map(|r| r[c]).collect()).collect()
    }

    fn max_diff(a: &Mat, b: &Mat) -> f64 {
        a.iter().flatten().zip(b.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
    }

    fn irrep_mat(group: Cyclic, k: usize, g: usize) -> Mat {
        let s = group.irrep_size(k);
        let m = group.irrep(k, g);
        (0..s).map(|r| m[r][..s].to_vec()).collect()
    }

    #[test]
    fn irreps_are_homomorphisms() {
        for order in ORDERS {
            let group = Cyclic::new(order);
            let sizes: usize = group.irreps().into_iter().map(|k| group.irrep_size(k)).sum();
            assert_eq!(sizes, order, "C{order}: the irreps' sizes add up to the regular representation");
            for k in group.irreps() {
                let s = group.irrep_size(k);
                assert_eq!(
                    irrep_mat(group, k, 0),
                    if s == 1 { vec![vec![1.0]] } else { vec![vec![1.0, 0.0], vec![0.0, 1.0]] }
                );
                for g in 0..order {
                    for h in 0..order {
                        let d = max_diff(
                            &mul(&irrep_mat(group, k, g), &irrep_mat(group, k, h)),
                            &irrep_mat(group, k, (g + h) % order),
                        );
                        assert!(d < 1e-12, "C{order} irrep {k}: psi({g}) psi({h}) != psi({}) by {d}", (g + h) % order);
                    }
                }
            }
        }
        // C8: the sign irrep and the rotation by 45 degrees.
        let c8 = Cyclic::C8;
        assert_eq!(c8.irreps(), vec![0, 1, 2, 3, 4]);
        assert_eq!(c8.irrep(4, 3)[0][0], -1.0);
        let r = c8.irrep(1, 1);
        assert!((r[1][0] - 0.5f64.sqrt()).abs() < 1e-15 && (r[0][1] + 0.5f64.sqrt()).abs() < 1e-15);
        // C3 has no sign irrep: frequency 1 is a rotation by 120 degrees.
        assert_eq!((Cyclic::new(3).irreps(), Cyclic::new(3).irrep_size(1)), (vec![0, 1], 2));
    }

    #[test]
    #[should_panic(expected = "at least 2")]
    fn the_trivial_group_is_refused() {
        let _ = Cyclic::new(1);
    }

    #[test]
    fn regular_representation_is_the_cyclic_shift() {
        let r2 = Cyclic::C8.regular(2);
        assert_eq!(r2[2][0], 1.0);
        assert_eq!(r2[1][7], 1.0);
        for order in ORDERS {
            let group = Cyclic::new(order);
            for g in 0..order {
                for h in 0..order {
                    assert_eq!(mul(&group.regular(g), &group.regular(h)), group.regular((g + h) % order));
                }
            }
        }
    }

    #[test]
    fn change_of_basis_is_orthogonal_and_block_diagonalises() {
        for order in ORDERS {
            let group = Cyclic::new(order);
            let q = FieldType::Regular.change_of_basis(group);
            let id: Mat = (0..order).map(|r| (0..order).map(|c| if r == c { 1.0 } else { 0.0 }).collect()).collect();
            assert!(max_diff(&mul(&q, &transpose(&q)), &id) < 1e-14, "C{order}: Q is not orthogonal");
            for g in 0..order {
                let mut d = vec![vec![0.0; order]; order];
                for (k, off, s) in blocks(group, FieldType::Regular) {
                    let m = group.irrep(k, g);
                    for u in 0..s {
                        for w in 0..s {
                            d[off + u][off + w] = m[u][w];
                        }
                    }
                }
                let rho = mul(&mul(&q, &d), &transpose(&q));
                let diff = max_diff(&rho, &FieldType::Regular.rho(group, g));
                assert!(diff < 1e-14, "C{order}, g = {g}: Q D Q^T differs from the shift by {diff}");
            }
            // The trivial column: every orientation channel weighs 1 / sqrt(N).
            assert!(q.iter().all(|r| (r[0] - (order as f64).sqrt().recip()).abs() < 1e-16));
        }
    }

    #[test]
    fn default_parameters_follow_e2cnn() {
        let p1 = BasisParams::e2cnn_default(3, 1);
        assert_eq!((p1.rings_px.clone(), p1.sigma_px.clone(), p1.max_frequency), (vec![0.0, 1.0], vec![0.005, 0.4], 2));
        assert_eq!(BasisParams::e2cnn_default(3, 2).max_frequency, 3);
        assert_eq!(BasisParams::e2cnn_default(3, 4).max_frequency, 7);
        assert_eq!(BasisParams::e2cnn_default(3, 4).max_frequency_per_ring, vec![0, 7]);
        let g = BasisParams::e2cnn_default(3, 2).grid_points();
        assert_eq!((g[0], g[4], g[5], g[8]), ([-2.0, 2.0], [0.0, 0.0], [2.0, 0.0], [2.0, -2.0]));
    }

    #[test]
    fn harmonics_enumerate_aliased_frequencies() {
        let c8 = Cyclic::C8;
        assert_eq!(offsets(c8, 3, 2, false).count(), 0);
        assert_eq!(offsets(c8, 6, 2, false).collect::<Vec<_>>(), vec![-1]);
        assert_eq!(offsets(c8, 0, 7, true).collect::<Vec<_>>(), vec![0]);
        // C4 aliases with step 4: 3 - 4 = -1 is within frequency 2.
        assert_eq!(offsets(Cyclic::new(4), 3, 2, false).collect::<Vec<_>>(), vec![-1]);
        // trivial -> frequency 1: cos and sin of the angle.
        let h = harmonics(c8, 0, 1, 2);
        assert_eq!(h.iter().map(|h| (h.frequency, h.gamma)).collect::<Vec<_>>(), vec![(1, 0.0), (1, FRAC_PI_2)]);
        // 3 -> 3 at max frequency 2: the difference (0) and the alias of the sum (6 - 8).
        let f: Vec<_> = harmonics(c8, 3, 3, 2).iter().map(|h| (h.frequency, h.s)).collect();
        assert_eq!(f, vec![(0, Some(0)), (-2, Some(1)), (0, Some(0)), (-2, Some(1))]);
        // sin(0) is not an element.
        assert_eq!(harmonics(c8, 0, 0, 2).len(), 1);
    }

    /// Every harmonic satisfies the angular constraint
    /// `H(phi + g 360/N deg) = psi_m(g) H(phi) psi_n(g)^T`, for every order tested.
    #[test]
    fn harmonics_are_intertwiners() {
        for order in ORDERS {
            let group = Cyclic::new(order);
            for n in group.irreps() {
                for m in group.irreps() {
                    for h in harmonics(group, n, m, 7) {
                        for g in 0..order {
                            for phi in [0.1, 1.3, -2.9] {
                                let cut = |b: [[f64; 2]; 2]| -> Mat {
                                    (0..group.irrep_size(m)).map(|r| b[r][..group.irrep_size(n)].to_vec()).collect()
                                };
                                let step = 2.0 * PI / order as f64;
                                let lhs = cut(h.sample(Some(phi + g as f64 * step)));
                                let rhs = mul(
                                    &mul(&irrep_mat(group, m, g), &cut(h.sample(Some(phi)))),
                                    &transpose(&irrep_mat(group, n, g)),
                                );
                                let d = max_diff(&lhs, &rhs);
                                assert!(d < 1e-12, "C{order} {h:?} at g = {g}, phi = {phi}: {d}");
                            }
                        }
                    }
                }
            }
        }
    }

    /// A negative control for the test above: a harmonic with the wrong frequency breaks it.
    #[test]
    fn a_wrong_frequency_is_not_an_intertwiner() {
        let group = Cyclic::C8;
        let mut h = harmonics(group, 0, 1, 2)[0];
        h.frequency += 1;
        let cut = |b: [[f64; 2]; 2]| -> Mat { (0..2).map(|r| b[r][..1].to_vec()).collect() };
        let lhs = cut(h.sample(Some(0.1 + PI / 4.0)));
        let rhs = mul(&irrep_mat(group, 1, 1), &cut(h.sample(Some(0.1))));
        assert!(max_diff(&lhs, &rhs) > 0.1);
    }

    #[test]
    fn basis_sizes_match_refs_layers() {
        let c8 = Cyclic::C8;
        let sizes: Vec<usize> =
            [(FieldType::Trivial, 1), (FieldType::Regular, 1), (FieldType::Regular, 2), (FieldType::Regular, 4)]
                .iter()
                .map(|&(t, d)| block_basis(c8, t, 3, d).n)
                .collect();
        assert_eq!(sizes, vec![6, 48, 64, 126]);
        let b = block_basis(c8, FieldType::Regular, 3, 1);
        assert_eq!(b.dims, [48, 8, 8, 9]);
        // Normalised: squared norm equals the output irrep's size.
        for order in ORDERS {
            let b = block_basis(Cyclic::new(order), FieldType::Regular, 3, 1);
            let block = order * order * 9;
            assert_eq!(b.dims[1..], [order, order, 9]);
            for (d, el) in b.elements.iter().enumerate() {
                let sq: f64 = b.data[d * block..(d + 1) * block].iter().map(|&x| (x as f64) * (x as f64)).sum();
                assert!((sq - el.harmonic.out_size as f64).abs() < 1e-5, "C{order} element {d}: {sq}");
            }
        }
    }

    /// The sampled kernel obeys `K(R_g x)[a][b] = K(x)[a - g][b - g]` for the rotations that map
    /// the grid onto itself (90 degrees, `g = N / 4`), for every order divisible by 4.
    #[test]
    fn sampled_kernels_commute_with_quarter_turns() {
        for order in [4usize, 8, 16] {
            let group = Cyclic::new(order);
            let g = order / 4;
            for (input, d) in [(FieldType::Trivial, 1), (FieldType::Regular, 1), (FieldType::Regular, 2)] {
                let b = block_basis(group, input, 3, d);
                let [n, o, i, _] = b.dims;
                for e in 0..n {
                    for ky in 0..3 {
                        for kx in 0..3 {
                            // A quarter turn counter-clockwise: (x, y) -> (-y, x), i.e. tap
                            // (ky, kx) -> (2 - kx, ky).
                            let (ry, rx) = (2 - kx, ky);
                            for a in 0..o {
                                for c in 0..i {
                                    let src_a = (a + order - g) % order;
                                    let src_c = if i == 1 { 0 } else { (c + order - g) % order };
                                    let lhs = b.get(e, a, c, ry * 3 + rx);
                                    let rhs = b.get(e, src_a, src_c, ky * 3 + kx);
                                    assert!(
                                        (lhs - rhs).abs() < 1e-6,
                                        "C{order} {input:?} d{d} element {e}: {lhs} vs {rhs}"
                                    );
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn evaluate_reproduces_the_grid_samples() {
        let b = block_basis(Cyclic::C8, FieldType::Regular, 3, 2);
        for (p, pt) in b.params.grid_points().into_iter().enumerate() {
            let v = b.evaluate(pt);
            for d in 0..b.n {
                for ab in 0..64 {
                    assert!((v[d * 64 + ab] as f32 - b.get(d, ab / 8, ab % 8, p)).abs() < 1e-7);
                }
            }
        }
    }

    #[test]
    fn bias_expansion_broadcasts_each_field() {
        let c8 = Cyclic::C8;
        let m = regular_bias_expansion(c8, 2);
        assert_eq!(m.len(), 32);
        let s = (1.0 / 8f64.sqrt()) as f32;
        assert_eq!((m[0], m[1], m[2 * 8 + 1], m[2 * 8]), (s, 0.0, s, 0.0));
        assert_eq!(expand_regular_bias(c8, &[2.0, -1.0]), [vec![2.0 * s; 8], vec![-s; 8]].concat());
        assert_eq!(expand_regular_bias(Cyclic::new(4), &[1.0]), vec![0.5; 4]);
    }
}
