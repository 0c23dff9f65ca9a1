//! `ref-dataset completions SHELL` and `ref-dataset man`: shell completions (`clap_complete`)
//! and roff manual pages (`clap_mangen`) generated from the command line's own definition, so
//! they never drift from it.

use std::path::PathBuf;

use anyhow::Context as _;
use clap::Args;
use clap_complete::Shell;

#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell.
    #[arg(value_enum)]
    pub shell: Shell,
}

#[derive(Debug, Args)]
pub struct ManArgs {
    /// Write `ref-dataset.1` and a page per subcommand (`ref-dataset-render.1`, ...) here
    /// instead of printing the main page.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn completions(args: &CompletionsArgs, mut command: clap::Command) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut script = Vec::new();
    clap_complete::generate(args.shell, &mut command, "ref-dataset", &mut script);
    match std::io::stdout().write_all(&script) {
        // A reader that stops early (`| head`) is not an error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other.context("writing the completions"),
    }
}

/// The roff page of `command`.
fn page(command: clap::Command) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    clap_mangen::Man::new(command).render(&mut out).context("rendering the manual page")?;
    Ok(out)
}

pub fn man(args: &ManArgs, command: clap::Command) -> anyhow::Result<()> {
    let Some(dir) = &args.out else {
        use std::io::Write as _;
        std::io::stdout().write_all(&page(command)?).context("writing the manual page")?;
        return Ok(());
    };
    let command = command.version(env!("CARGO_PKG_VERSION"));
    let mut written = vec![dir.join("ref-dataset.1")];
    ref_dataset_format::write_atomic(&written[0], &page(command.clone())?)?;
    for sub in command.get_subcommands() {
        let name = format!("ref-dataset-{}", sub.get_name());
        let path = dir.join(format!("{name}.1"));
        ref_dataset_format::write_atomic(&path, &page(sub.clone().name(name))?)?;
        written.push(path);
    }
    for p in &written {
        println!("wrote {}", p.display());
    }
    Ok(())
}
