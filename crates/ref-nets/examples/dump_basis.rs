//! Writes ReF's C8 steerable bases (`ref_nets::steerable::c8_block_basis`) for the kernel sizes
//! and dilations given, one text file each, for `bench/e2cnn_basis.py` to compare against
//! e2cnn's `sampled_basis`: the golden files cover the 3x3 layers only.
//!
//! `dump_basis OUT_DIR [KERNEL:DILATION ...]` (default `3:1 3:2 3:4 5:1 5:2 5:4`) writes
//! `OUT_DIR/{trivial,regular}_K_D.txt`: the dimensions on the first line, the values after.
use std::path::PathBuf;

use ref_nets::steerable::{FieldType, c8_block_basis};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().ok_or("usage: dump_basis OUT_DIR [KERNEL:DILATION ...]")?);
    let mut forms: Vec<(usize, usize)> = Vec::new();
    for a in args {
        let (k, d) = a.split_once(':').ok_or_else(|| format!("{a}: expected KERNEL:DILATION"))?;
        forms.push((k.parse()?, d.parse()?));
    }
    if forms.is_empty() {
        forms = vec![(3, 1), (3, 2), (3, 4), (5, 1), (5, 2), (5, 4)];
    }
    std::fs::create_dir_all(&out)?;
    for (input, name) in [(FieldType::Trivial, "trivial"), (FieldType::Regular, "regular")] {
        for &(k, d) in &forms {
            if k == 0 || d == 0 {
                return Err(format!("{k}:{d}: kernel and dilation must be positive").into());
            }
            let b = c8_block_basis(input, k, d);
            let values: Vec<String> = b.data.iter().map(|v| format!("{v:e}")).collect();
            let [n, o, i, taps] = b.dims;
            std::fs::write(
                out.join(format!("{name}_{k}_{d}.txt")),
                format!("{n} {o} {i} {taps}\n{}\n", values.join(" ")),
            )?;
        }
    }
    Ok(())
}
