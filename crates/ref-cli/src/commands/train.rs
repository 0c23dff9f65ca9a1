//! `ref-dataset train`: trains ReF or the RoRD-style baseline on rendered and synthetic pairs
//! (`ref-train`), with a progress bar, periodic checkpoints, a loss log and `--resume`.

use crate::exit::usage;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::ProgressBar;
use ref_train::model::Arch;
use ref_train::train::{InitFrom, TrainConfig, Trainer, saved_config, state_dir};

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The network: `ref` (C8-steerable, no rotation augmentation) or `rord-style` (the R2D2
    /// architecture with rotation augmentation).
    #[arg(long, value_parser = ["ref", "rord-style"])]
    pub arch: String,
    /// The inference checkpoint to write (rewritten at every checkpoint); the training state
    /// goes to `<OUT>.train/`.
    #[arg(long)]
    pub out: PathBuf,
    /// Train until this many steps are done (in total, over resumed runs).
    #[arg(long, default_value_t = 1000, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=1_000_000_000))]
    pub steps: usize,
    /// Continue the run whose state is beside `--out`.
    #[arg(long)]
    pub resume: bool,
    /// Pairs per step.
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=4096))]
    pub batch: Option<usize>,
    /// Adam learning rate.
    #[arg(long, value_parser = crate::args::learning_rate)]
    pub lr: Option<f64>,
    /// Seed of the initial weights and of the loss's sampling.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Seed of the pair stream.
    #[arg(long)]
    pub data_seed: Option<u64>,
    /// Steps between checkpoints.
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub checkpoint_every: Option<usize>,
    /// Side of the square training crops, pixels.
    #[arg(long, value_parser = clap::value_parser!(u32)
        .range(i64::from(ref_train::data::MIN_SIDE_PX)..=i64::from(ref_raster::MAX_IMAGE_SIDE)))]
    pub crop: Option<u32>,
    /// Size of the renders the crops are cut from, WIDTHxHEIGHT [default: 640x480, the
    /// benchmark's].
    #[arg(long)]
    pub render_size: Option<String>,
    /// ReF only: regular fields per layer, comma-separated [default: the recipe's
    /// 4,4,8,8,32; the paper's network: 4,8,16,32,64].
    #[arg(long, value_delimiter = ',')]
    pub fields: Option<Vec<usize>>,
    /// ReF only: the dilation of each layer, comma-separated, as many as --fields [default:
    /// 1,1,2,2,4; undilated: 1,1,1,1,1].
    #[arg(long, value_delimiter = ',')]
    pub dilations: Option<Vec<usize>>,
    /// ReF only: the side of every layer's filter, odd [default: 3].
    #[arg(long)]
    pub kernel: Option<usize>,
    /// ReF only: the order N of the rotation group C_N, each field's orientation channels
    /// [default: 8; the paper's ablation: 4, 8, 16]; 2 to 64 (`ref_nets::refnet::MAX_GROUP`).
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(2..=64))]
    pub group: Option<usize>,
    /// ReF only: standard 3x3 convolutions after group pooling, stride 1 (the paper's ablation,
    /// which loses equivariance) [default: 0]; 0 to 8.
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(0..=8))]
    pub post_convs: Option<usize>,
    /// RoRD-style only: R2D2's channel multiplier, `mchan` (channels 8, 8, 16, 16, 32, 32 x
    /// mchan, then the descriptor) [default: 2; R2D2's published network: 4].
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=64))]
    pub mchan: Option<usize>,
    /// RoRD-style only: the descriptor dimension [default: 128].
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=4096))]
    pub dim: Option<usize>,
    /// How the training views look: `plain` (unlit, with a colour tint: what the shipped
    /// weights saw) or `random` (each view under its own flight conditions, drawn from
    /// ranges spanning the benchmark's presets: sun direction, colour and shadows, exposure,
    /// white balance, vignetting, tone curve, sensor noise, motion blur, JPEG, haze; no tint)
    /// [default: plain].
    #[arg(long, value_parser = ["plain", "random"])]
    pub conditions: Option<String>,
    /// With `--conditions random`: phase the conditions in over the first N steps (step s
    /// renders a pair under conditions with probability about s / N, otherwise plainly)
    /// [default: 0, all from the first step].
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<u64>::new().range(0..=1_000_000_000))]
    pub conditions_ramp: Option<u64>,
    /// RoRD-style only: how `b`'s rotation is drawn. `adaptive` (the recipe): within a range
    /// that starts at 0 and widens while the network keeps its mean AP at 0.5; `full`:
    /// uniformly over 0-360 degrees from the first step (RoRD's own recipe, which fine-tunes a
    /// pretrained network; from random weights this collapsed, see docs/training.md)
    /// [default: adaptive].
    #[arg(long, value_parser = ["adaptive", "full"])]
    pub rotation: Option<String>,
    /// RoRD-style with the adaptive range: degrees the range widens by (either way) after each
    /// step whose last 25 steps kept the mean AP at 0.5 [default: 0.45, the full circle in 400
    /// steps at the earliest]; a pretrained `--init` network matches well from the start and
    /// can widen faster. Above 0, at most 180.
    #[arg(long, value_name = "DEG", value_parser = rotation_step)]
    pub rotation_step_deg: Option<f64>,
    /// Fine-tune: start from this checkpoint's weights and BatchNorm statistics instead of a
    /// random initialisation (Adam starts afresh). An official R2D2 checkpoint for
    /// `--arch rord-style` (`r2d2_WASF_N16.pt`: its `net` entry sets --mchan and --dim, so
    /// RoRD-style becomes RoRD's own recipe, a pretrained network fine-tuned with rotation
    /// augmentation), or a checkpoint `ref-dataset train` wrote for the same architecture.
    /// Its SHA-256 goes into `config.json`; weights derived from a published checkpoint keep
    /// its licence (the official R2D2 weights: CC BY-NC-SA 3.0).
    #[arg(long, value_name = "CHECKPOINT")]
    pub init: Option<PathBuf>,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `--rotation-step-deg`: above 0, at most 180.
fn rotation_step(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v > 0.0 && v <= 180.0 => Ok(v),
        _ => Err(format!("`{s}`: degrees above 0, at most 180")),
    }
}

/// The architecture `arch` with the architecture flags applied.
fn with_arch_flags(arch: &Arch, args: &TrainArgs) -> Result<Arch> {
    let ref_flags = args.fields.is_some()
        || args.dilations.is_some()
        || args.kernel.is_some()
        || args.group.is_some()
        || args.post_convs.is_some();
    let rord_flags = args.mchan.is_some() || args.dim.is_some();
    let (fields, dilations, kernel, group, post_convs) = match arch {
        Arch::Ref { .. } if rord_flags => usage!("--mchan and --dim are settings of --arch rord-style"),
        Arch::RordStyle { .. } if ref_flags => {
            usage!("--fields, --dilations, --kernel, --group and --post-convs are settings of --arch ref")
        }
        Arch::RordStyle { mchan, dim } => {
            return Ok(Arch::RordStyle { mchan: args.mchan.unwrap_or(*mchan), dim: args.dim.unwrap_or(*dim) });
        }
        Arch::Ref { fields, dilations, kernel, group, post_convs } => (fields, dilations, kernel, group, post_convs),
    };
    let fields = args.fields.clone().unwrap_or_else(|| fields.clone());
    let dilations = match &args.dilations {
        Some(d) => d.clone(),
        None if fields.len() == dilations.len() => dilations.clone(),
        None => usage!("--fields lists {} layers: give --dilations for each of them", fields.len()),
    };
    let (kernel, group) = (args.kernel.unwrap_or(*kernel), args.group.unwrap_or(*group));
    let post_convs = args.post_convs.unwrap_or(*post_convs);
    let arch = Arch::Ref { fields, dilations, kernel, group, post_convs };
    if let Some(problem) = arch.problem() {
        usage!("--fields, --dilations, --kernel, --group, --post-convs: {problem}");
    }
    Ok(arch)
}

pub fn run(args: &TrainArgs) -> Result<()> {
    let recipe = TrainConfig::recipe(&args.arch).with_context(|| format!("unknown --arch {}", args.arch))?;
    // A resumed run continues with its own settings (the recipe may have changed since it
    // started); flags given with --resume must agree with them.
    let saved = if args.resume { saved_config(&args.out).context("cannot resume")? } else { None };
    let mut config = match saved {
        Some(saved) if saved.arch.name() != recipe.arch.name() => bail!(
            "{}: the run here trains {}, not {} (see config.json)",
            state_dir(&args.out).display(),
            saved.arch.name(),
            args.arch
        ),
        Some(saved) => saved,
        None => recipe,
    };
    match (&args.init, args.resume) {
        (Some(path), true) => {
            // The run continues from its own state; --init may only name the file it began from.
            let now = InitFrom::of(path).with_context(|| format!("--init {}", path.display()))?;
            match &config.init {
                Some(began) if began.sha256 == now.sha256 => {}
                Some(began) => bail!(
                    "{}: the run here was fine-tuned from {} (SHA-256 {}), not --init {} (SHA-256 {})",
                    state_dir(&args.out).display(),
                    began.path.display(),
                    began.sha256,
                    path.display(),
                    now.sha256
                ),
                None => bail!(
                    "{}: the run here started from random weights, not from --init {}",
                    state_dir(&args.out).display(),
                    path.display()
                ),
            }
        }
        (Some(path), false) => {
            let (init, arch) = InitFrom::read(path).context("--init")?;
            if arch.name() != config.arch.name() {
                usage!(
                    "--init {} holds a {} network, not {}: train it with --arch {}",
                    path.display(),
                    arch.name(),
                    args.arch,
                    arch.name()
                );
            }
            // The checkpoint decides the architecture; flags may restate it, not change it.
            let flagged = with_arch_flags(&arch, args)?;
            if flagged != arch {
                usage!(
                    "--init {} holds {}; the architecture flags ask for {}: leave them out",
                    path.display(),
                    serde_json::to_string(&arch).unwrap_or_default(),
                    serde_json::to_string(&flagged).unwrap_or_default()
                );
            }
            config.arch = arch;
            config.init = Some(init);
        }
        (None, _) => {}
    }
    // On --resume, architecture flags that change the saved run are refused by
    // `Trainer::open` with the other settings.
    config.arch = with_arch_flags(&config.arch, args)?;
    if let Some(b) = args.batch {
        config.batch = b;
    }
    if let Some(lr) = args.lr {
        config.lr = lr;
    }
    if let Some(s) = args.seed {
        config.seed = s;
    }
    if let Some(s) = args.data_seed {
        config.data_seed = s;
    }
    if let Some(c) = args.checkpoint_every {
        config.checkpoint_every = c;
    }
    if let Some(c) = args.crop {
        config.data.view.crop_width = c;
        config.data.view.crop_height = c;
    }
    if let Some(s) = &args.render_size {
        let (w, h) = crate::args::parse_size("--render-size", s)?;
        // The same bounds as the configuration's check, named as the flag.
        let (min, max) = (ref_train::data::MIN_SIDE_PX, ref_raster::MAX_IMAGE_SIDE);
        if w.min(h) < min || w.max(h) > max {
            usage!("--render-size {s}: each side must be {min}..={max} pixels");
        }
        config.data.view.render_width = w;
        config.data.view.render_height = h;
    }
    match args.conditions.as_deref() {
        Some("random") => {
            config.data.conditions = ref_train::data::ConditionsConfig::random();
            config.data.tint.enabled = false;
        }
        Some(_) => {
            config.data.conditions = ref_train::data::ConditionsConfig::default();
            config.data.tint = ref_train::data::TintConfig::default();
        }
        None => {}
    }
    if let Some(how) = args.rotation.as_deref() {
        if !config.data.rotation.enabled {
            usage!("--rotation is a setting of --arch rord-style (ReF trains without rotation augmentation)");
        }
        if how == "full" {
            config.data.rotation.adaptive = None;
            config.data.rotation.ramp_pairs = 0;
        } else if let Some(recipe) = TrainConfig::recipe(&args.arch) {
            config.data.rotation.adaptive = recipe.data.rotation.adaptive;
            config.data.rotation.ramp_pairs = recipe.data.rotation.ramp_pairs;
        }
    }
    if let Some(step) = args.rotation_step_deg {
        match config.data.rotation.adaptive.as_mut().filter(|_| config.data.rotation.enabled) {
            Some(a) => a.step_deg = step,
            None => usage!("--rotation-step-deg sets the adaptive rotation range, which this run does not use"),
        }
    }
    if let Some(steps) = args.conditions_ramp {
        if !config.data.conditions.enabled {
            usage!("--conditions-ramp phases in --conditions random, which this run does not use");
        }
        config.data.conditions.ramp_pairs = steps.saturating_mul(config.batch as u64);
    }
    if args.out.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        usage!("{}: --out must name a .safetensors file", args.out.display());
    }
    let _lock = crate::args::lock(&state_dir(&args.out), None, "ref-dataset train")?;
    crate::args::sweep_beside(&args.out);
    let mut trainer = Trainer::open(config, &args.out, args.resume)
        .with_context(|| format!("{}: cannot start training", args.out.display()))?;
    for w in &trainer.warnings {
        eprintln!("warning: {w}");
    }
    let start = trainer.step;
    if start >= args.steps {
        if start > 0 && !args.out.exists() {
            // The inference checkpoint is missing (or was removed to be rewritten by this
            // version): write it again from the state.
            trainer.checkpoint().with_context(|| format!("{}: cannot write the checkpoint", args.out.display()))?;
            eprintln!("{}: rewritten from the training state at step {start}", args.out.display());
        } else {
            eprintln!("{}: already trained for {start} steps (--steps {})", args.out.display(), args.steps);
        }
        return Ok(());
    }
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(args.steps as u64) };
    bar.set_style(crate::progress::style(
        "{msg:>10} [{bar:30}] {pos}/{len} steps  {rate}  ETA {eta_precise}  {prefix}",
    ));
    bar.set_message(args.arch.clone());
    bar.set_position(start as u64);
    bar.reset_eta();
    bar.enable_steady_tick(Duration::from_millis(500));
    let result = trainer.run(args.steps, |e| {
        bar.set_position(e.step as u64);
        bar.set_prefix(format!(
            "loss {:.3} (ap {:.3} cosim {:.3} peaky {:.3}; mean AP {:.3}, reliability {:.3}){}",
            e.total,
            e.reliability,
            e.cosim,
            e.peaky,
            e.ap.unwrap_or(f32::NAN),
            e.confidence.unwrap_or(f32::NAN),
            e.rotation_range_deg.map(|r| format!(", rotation +-{r:.0} deg")).unwrap_or_default()
        ));
    });
    bar.finish_and_clear();
    result.with_context(|| format!("{}: training stopped at step {}", args.out.display(), trainer.step))?;
    let last = trainer.log.last();
    eprintln!(
        "{}: {} steps of {} (loss {:.4}); state and loss log in {}",
        args.out.display(),
        trainer.step,
        args.arch,
        last.map_or(f32::NAN, |e| e.total),
        state_dir(&args.out).display()
    );
    Ok(())
}
