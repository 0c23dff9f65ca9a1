//! The from-first-principles steerable basis ([`ref_nets::steerable`]) against e2cnn's own
//! buffers (`../shared/golden/ref_c8/README.md` for C8; `tests/data/e2cnn_cn_basis.json` for C4
//! and C16), and its equivariance on its own.
//!
//! Tolerances and why:
//! - `sampled_basis` 1e-6 abs: e2cnn samples in float64, rounds to float32 and normalises in
//!   float32; we normalise in float64 and round once, so the two may differ by a few float32
//!   ulps of values up to 0.36 (measured: 3.0e-8 for layer 1, 7.5e-9 for layers 2-4, 3e-23
//!   for layer 5).
//! - `bias_expansion` exact: both are `1 / sqrt(8)` rounded from float64.
//! - Filters expanded from the golden coefficients vs `exported/conv*_weight.npy` 1e-6 abs: the
//!   basis rounding above times coefficients of size about 0.1 to 1, plus summation order
//!   (the README measured 4.5e-8 for a numpy expansion of e2cnn's own basis; we measure at
//!   most 4.5e-8).
//! - 90-degree equivariance 1e-6: the rotation is a permutation of taps and channels, so at
//!   most float32 rounding of the expansion could remain (measured: exactly 0).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use ref_nets::steerable::{Basis, Cyclic, FieldType, block_basis, expand_regular_bias, regular_bias_expansion};

use ref_testkit as common;

/// ReF's layers: e2cnn module index of the `R2Conv`, input type, output fields, dilation.
const LAYERS: [(usize, FieldType, usize, usize); 5] = [
    (0, FieldType::Trivial, 4, 1),
    (3, FieldType::Regular, 8, 1),
    (6, FieldType::Regular, 16, 2),
    (9, FieldType::Regular, 32, 2),
    (12, FieldType::Regular, 64, 4),
];

fn golden_dir() -> Option<PathBuf> {
    common::shared().map(|s| s.join("golden/ref_c8"))
}

/// The flat dump: key -> file, from `index.tsv`.
fn flat_index(dir: &Path) -> HashMap<String, PathBuf> {
    let flat = dir.join("e2cnn_state_dict_flat");
    let tsv = std::fs::read_to_string(flat.join("index.tsv")).unwrap_or_else(|e| panic!("{}: {e}", flat.display()));
    tsv.lines()
        .skip(1)
        .filter_map(|l| {
            let mut cols = l.split('\t');
            Some((cols.nth(1)?.to_string(), flat.join(l.split('\t').next()?)))
        })
        .collect()
}

fn npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let t = ref_weights::read_npy(path).unwrap_or_else(|e| panic!("{e}"));
    (t.shape.clone(), t.to_f32().unwrap_or_else(|e| panic!("{e}")))
}

fn tensor(index: &HashMap<String, PathBuf>, key: &str) -> (Vec<usize>, Vec<f32>) {
    npy(index.get(key).unwrap_or_else(|| panic!("no `{key}` in index.tsv")))
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

fn fields_in(t: FieldType, prev_fields: usize) -> usize {
    if t == FieldType::Trivial { 3 } else { prev_fields }
}

#[test]
fn sampled_basis_equals_e2cnn_for_every_layer() {
    let Some(dir) = golden_dir() else { return };
    let index = flat_index(&dir);
    for &(conv, input, _, dilation) in &LAYERS {
        let ours = block_basis(Cyclic::C8, input, 3, dilation);
        let key =
            format!("body.{conv}._basisexpansion.block_expansion_('{}', 'regular').sampled_basis", input.e2cnn_name());
        let (shape, golden) = tensor(&index, &key);
        assert_eq!(shape, ours.dims.to_vec(), "body.{conv}: shape");
        let d = max_abs_diff(&ours.data, &golden);
        let peak = golden.iter().fold(0f32, |m, x| m.max(x.abs()));
        eprintln!(
            "body.{conv} ({input:?} -> regular, dilation {dilation}): {:?}, max abs diff {d:.2e} (values up to {peak:.3})",
            ours.dims
        );
        assert!(d <= 1e-6, "body.{conv}: sampled_basis differs by {d}");
    }
}

#[test]
fn bias_expansion_equals_e2cnn() {
    let Some(dir) = golden_dir() else { return };
    let index = flat_index(&dir);
    for &(conv, _, n_out, _) in &LAYERS {
        let (shape, golden) = tensor(&index, &format!("body.{conv}.bias_expansion"));
        assert_eq!(shape, vec![8 * n_out, n_out]);
        let d = max_abs_diff(&regular_bias_expansion(Cyclic::C8, n_out), &golden);
        eprintln!("body.{conv}.bias_expansion: max abs diff {d:.1e}");
        assert_eq!(d, 0.0, "body.{conv}: bias_expansion differs by {d}");
    }
}

/// The golden coefficients expanded with our basis give e2cnn's exported plain filters.
#[test]
fn expanded_golden_weights_equal_exported_filters() {
    let Some(dir) = golden_dir() else { return };
    let index = flat_index(&dir);
    let mut prev = 0;
    for (l, &(conv, input, n_out, dilation)) in LAYERS.iter().enumerate() {
        let n_in = fields_in(input, prev);
        let basis = block_basis(Cyclic::C8, input, 3, dilation);
        let (_, coef) = tensor(&index, &format!("body.{conv}.weights"));
        assert_eq!(coef.len(), basis.coefficients(n_out, n_in), "body.{conv}.weights");
        let w = basis.expand(&coef, n_out, n_in);
        let (shape, exported) = npy(&dir.join(format!("exported/conv{}_weight.npy", l + 1)));
        assert_eq!(shape, vec![8 * n_out, n_in * input.size(Cyclic::C8), 3, 3]);
        let dw = max_abs_diff(&w, &exported);

        let (_, bias) = tensor(&index, &format!("body.{conv}.bias"));
        let (_, exported_b) = npy(&dir.join(format!("exported/conv{}_bias.npy", l + 1)));
        let db = max_abs_diff(&expand_regular_bias(Cyclic::C8, &bias), &exported_b);
        eprintln!("conv{}: filter max abs diff {dw:.2e}, bias {db:.1e}", l + 1);
        assert!(dw <= 1e-6, "conv{}: filter differs by {dw}", l + 1);
        assert!(db <= 1e-7, "conv{}: bias differs by {db}", l + 1);
        prev = n_out;
    }
}

/// A small deterministic generator (xorshift64*), uniform in [-1, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40;
        (x as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    fn vec(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.next()).collect()
    }
}

/// A random OIHW filter in the span of `basis` for `n_out` x `n_in` fields.
fn random_filter(basis: &Basis, n_out: usize, n_in: usize, seed: u64) -> Vec<f32> {
    let coef = Rng(seed).vec(basis.coefficients(n_out, n_in));
    basis.expand(&coef, n_out, n_in)
}

/// The filter after rotating its taps by `g * 90` degrees counter-clockwise (x right, y up) and
/// shifting the orientation channels of every regular field by `2 g`:
/// `W'[a][b](R p) = W[a - 2g][b - 2g](p)`. Equivariance means `W' = W`.
fn rotate_90(w: &[f32], basis: &Basis, n_out: usize, n_in: usize) -> Vec<f32> {
    let [_, o, i, _] = basis.dims;
    let (cout, cin) = (n_out * o, n_in * i);
    let shift = |c: usize, size: usize| if size == 8 { c - c % 8 + (c % 8 + 6) % 8 } else { c };
    let mut out = vec![0.0; w.len()];
    for co in 0..cout {
        for ci in 0..cin {
            for ky in 0..3 {
                for kx in 0..3 {
                    // (x, y) = (kx - 1, 1 - ky) -> (-y, x) = (ky - 1, kx - 1).
                    let (ry, rx) = (2 - kx, ky);
                    out[((co * cin + ci) * 3 + ry) * 3 + rx] =
                        w[((shift(co, o) * cin + shift(ci, i)) * 3 + ky) * 3 + kx];
                }
            }
        }
    }
    out
}

#[test]
fn random_filters_are_exactly_equivariant_to_90_degrees() {
    for (seed, &(_, input, _, dilation)) in LAYERS.iter().enumerate() {
        let basis = block_basis(Cyclic::C8, input, 3, dilation);
        let (n_out, n_in) = (2, 3);
        let w = random_filter(&basis, n_out, n_in, 0x9e37_79b9_7f4a_7c15 ^ seed as u64);
        let peak = w.iter().fold(0f32, |m, x| m.max(x.abs()));
        let r1 = rotate_90(&w, &basis, n_out, n_in);
        let d = max_abs_diff(&r1, &w);
        // Four quarter turns are the identity (a check of the test's own rotation).
        let r4 = (0..3).fold(r1.clone(), |r, _| rotate_90(&r, &basis, n_out, n_in));
        assert_eq!(max_abs_diff(&r4, &w), 0.0);
        eprintln!("{input:?} -> regular, dilation {dilation}: 90-degree error {d:.2e} (filter values up to {peak:.2})");
        assert!(d <= 1e-6, "{input:?}, dilation {dilation}: 90-degree equivariance error {d}");
        assert!(max_abs_diff(&r1, &rotate_90(&r1, &basis, n_out, n_in)) <= 1e-6);
    }
}

/// One field pair's kernel `K(p) = sum_d c_d B_d(p)`, `[o][i]` flattened.
fn kernel_at(basis: &Basis, coef: &[f32], p: [f64; 2]) -> Vec<f64> {
    let v = basis.evaluate(p);
    let oi = basis.dims[1] * basis.dims[2];
    (0..oi).map(|ab| coef.iter().enumerate().map(|(d, &c)| c as f64 * v[d * oi + ab]).sum()).collect()
}

/// `rho_out(g) K rho_in(g)^-1` for one field pair: `K[a - g][b - g]` on regular fields.
fn shift_kernel(k: &[f64], o: usize, i: usize, g: usize) -> Vec<f64> {
    let back = |c: usize, size: usize| if size == 8 { (c + 8 - g) % 8 } else { c };
    (0..o * i).map(|ab| k[back(ab / i, o) * i + back(ab % i, i)]).collect()
}

fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

/// 45 degrees is a group element but not a symmetry of the pixel grid. Exact where it can be:
/// the centre tap, and the continuous kernel off the grid; on the 3x3 grid only approximate
/// (the rotated edge taps land between the corner taps, at radius d instead of d * sqrt(2)).
#[test]
fn filters_are_equivariant_to_45_degrees_where_measurable() {
    // Neighbours of the centre, counter-clockwise from east: (ky, kx).
    const RING: [(usize, usize); 8] = [(1, 2), (0, 2), (0, 1), (0, 0), (1, 0), (2, 0), (2, 1), (2, 2)];
    for (seed, &(_, input, _, dilation)) in LAYERS.iter().enumerate() {
        let basis = block_basis(Cyclic::C8, input, 3, dilation);
        let [n, o, i, taps] = basis.dims;
        let coef = Rng(0x51_7cc1_b727_220a ^ seed as u64).vec(n);
        let w = basis.expand(&coef, 1, 1); // [o][i][taps]
        let tap = |p: usize| -> Vec<f64> { (0..o * i).map(|ab| w[ab * taps + p] as f64).collect() };

        // The centre tap is fixed by every rotation: K(0) = rho(1) K(0) rho(1)^-1.
        let c = tap(4);
        let centre = rel_err(&shift_kernel(&c, o, i, 1), &c);

        // The continuous kernel at arbitrary points: K(R45 p) = rho(1) K(p) rho(1)^-1.
        let (cos, sin) = (std::f64::consts::FRAC_PI_4.cos(), std::f64::consts::FRAC_PI_4.sin());
        let mut continuous = 0f64;
        for p in [[0.3, 0.7], [1.1, -0.4], [-0.9, -1.6], [2.2, 0.5], [0.0, 3.9]] {
            let p = [p[0] * dilation as f64, p[1] * dilation as f64];
            let k = kernel_at(&basis, &coef, p);
            let rotated = kernel_at(&basis, &coef, [cos * p[0] - sin * p[1], sin * p[0] + cos * p[1]]);
            if k.iter().any(|x| x.abs() > 1e-6) {
                continuous = continuous.max(rel_err(&rotated, &shift_kernel(&k, o, i, 1)));
            }
        }

        // On the grid: the tap at the next ring position vs the shifted tap.
        let (mut num, mut den) = (0f64, 0f64);
        for j in 0..8 {
            let (from, to) = (RING[j], RING[(j + 1) % 8]);
            let expect = shift_kernel(&tap(from.0 * 3 + from.1), o, i, 1);
            let got = tap(to.0 * 3 + to.1);
            num += got.iter().zip(&expect).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
            den += expect.iter().map(|y| y * y).sum::<f64>();
        }
        let grid = (num / den).sqrt();
        eprintln!(
            "{input:?} -> regular, dilation {dilation}: 45-degree relative error: centre tap {centre:.1e}, \
             continuous kernel {continuous:.1e}, 3x3 ring taps {grid:.3}"
        );
        assert!(centre <= 1e-6, "centre tap not C8-invariant: {centre}");
        assert!(continuous <= 1e-9, "continuous kernel not 45-degree equivariant: {continuous}");
        assert!(grid.is_finite());
    }
}

/// One form of `tests/data/e2cnn_cn_basis.json` (see `bench/e2cnn_basis.py --write-golden`).
#[derive(serde::Deserialize)]
struct CompactForm {
    group: usize,
    input: String,
    kernel: usize,
    dilation: usize,
    shape: Vec<usize>,
    sq_norm: Vec<f64>,
    projections: Vec<Vec<f64>>,
}

/// The compact figures of our basis, as the script computes e2cnn's.
fn compact(basis: &Basis) -> (Vec<f64>, Vec<Vec<f64>>) {
    let len = basis.dims[1..].iter().product::<usize>();
    let elements: Vec<&[f32]> = basis.data.chunks_exact(len).collect();
    let sq = elements.iter().map(|e| e.iter().map(|&x| f64::from(x) * f64::from(x)).sum()).collect();
    let proj = (0..3)
        .map(|m| {
            elements
                .iter()
                .map(|e| {
                    e.iter()
                        .enumerate()
                        .map(|(j, &x)| f64::from(x) * (0.37 * j as f64 + 0.9 * m as f64 + 0.1).sin())
                        .sum()
                })
                .collect()
        })
        .collect();
    (sq, proj)
}

fn compact_golden() -> Vec<CompactForm> {
    #[derive(serde::Deserialize)]
    struct Doc {
        forms: Vec<CompactForm>,
    }
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/e2cnn_cn_basis.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str::<Doc>(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display())).forms
}

/// The largest difference of the compact figures (squared norms and projections).
fn compact_diff(basis: &Basis, form: &CompactForm) -> f64 {
    let (sq, proj) = compact(basis);
    let mut d = 0f64;
    for (a, b) in sq.iter().zip(&form.sq_norm).chain(proj.iter().flatten().zip(form.projections.iter().flatten())) {
        d = d.max((a - b).abs());
    }
    d
}

/// C4 and C16 (the paper's group-order ablation, `train --group`) against e2cnn 0.2.3's bases,
/// held in the repository in compact form: the shape, and per element its squared norm and three
/// fixed projections. Tolerance 1e-4: the values differ by at most 3e-8 (measured by
/// `bench/e2cnn_basis.py` on the full bases, 2026-12-24), summed over up to 2,304 values with
/// weights of at most 1; a wrong or misordered element moves these figures by about 1.
#[test]
fn c4_and_c16_bases_equal_e2cnn() {
    let forms = compact_golden();
    assert_eq!(forms.len(), 12, "C4 and C16, trivial and regular input, dilations 1, 2, 4");
    for form in &forms {
        let input = if form.input == "trivial" { FieldType::Trivial } else { FieldType::Regular };
        let ours = block_basis(Cyclic::new(form.group), input, form.kernel, form.dilation);
        let what = format!("C{} {} 3x3 dilation {}", form.group, form.input, form.dilation);
        assert_eq!(ours.dims.to_vec(), form.shape, "{what}: shape");
        let d = compact_diff(&ours, form);
        eprintln!("{what}: {:?}, largest difference of the compact figures {d:.1e}", ours.dims);
        assert!(d <= 1e-4, "{what}: differs from e2cnn by {d}");
    }
}

/// The negative control of the test above: a basis with two elements swapped, or with one
/// element's sign flipped, fails the same comparison.
#[test]
fn the_compact_comparison_detects_a_changed_basis() {
    let forms = compact_golden();
    let form = forms
        .iter()
        .find(|f| f.group == 16 && f.input == "regular" && f.dilation == 1)
        .unwrap_or_else(|| panic!("C16 form"));
    let good = block_basis(Cyclic::new(16), FieldType::Regular, 3, 1);
    let len = good.dims[1..].iter().product::<usize>();
    let mut swapped = good.clone();
    let (a, b) = swapped.data.split_at_mut(len);
    a.swap_with_slice(&mut b[..len]);
    let mut flipped = good.clone();
    flipped.data[5 * len..6 * len].iter_mut().for_each(|x| *x = -*x);
    assert!(compact_diff(&good, form) <= 1e-4);
    for (what, basis) in [("swapped", &swapped), ("flipped", &flipped)] {
        let d = compact_diff(basis, form);
        assert!(d > 0.1, "{what}: the comparison cannot fail ({d})");
    }
}
