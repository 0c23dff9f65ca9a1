//! `ref-dataset conditions`: the flight-condition presets (`list`), and one preset or file
//! resolved for both flights (`show`).

use clap::{Args, Subcommand};
use ref_conditions::{Conditions, ConditionsFile, Flight, Preset, presets};

#[derive(Debug, Subcommand)]
pub enum ConditionsCommand {
    /// Every preset, with what it changes between the reference and the query flight.
    List(ListArgs),
    /// A preset or a conditions file (.toml, .json), resolved for both flights.
    Show(ShowArgs),
}

#[derive(Debug, Args)]
pub struct ListArgs {
    /// Print JSON (every field of both flights) instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct ShowArgs {
    /// A preset name or a conditions file.
    pub conditions: String,
    /// Print JSON instead of TOML.
    #[arg(long)]
    pub json: bool,
}

fn resolve_pair(arg: &str) -> anyhow::Result<Preset> {
    Ok(match ConditionsFile::from_arg(arg)? {
        ConditionsFile::Pair(p) => *p,
        single @ ConditionsFile::Single(_) => Preset {
            name: arg.to_owned(),
            description: "one flight's conditions (used for whichever flight is rendered)".into(),
            reference: single.for_flight(Flight::Reference),
            query: single.for_flight(Flight::Query),
        },
    })
}

pub fn run(c: ConditionsCommand) -> anyhow::Result<()> {
    match c {
        ConditionsCommand::List(a) => {
            let all = presets();
            if a.json {
                println!("{}", serde_json::to_string_pretty(&all)?);
                return Ok(());
            }
            for p in &all {
                println!("{}: {}", p.name, p.description);
                println!("    reference: {}", p.reference.summary());
                println!("    query:     {}", p.query.summary());
            }
            println!("\n`ref-dataset conditions show NAME` prints every field; a .toml or .json file is a preset.");
            Ok(())
        }
        ConditionsCommand::Show(a) => {
            let p = resolve_pair(&a.conditions)?;
            if a.json {
                println!("{}", serde_json::to_string_pretty(&p)?);
            } else {
                #[derive(serde::Serialize)]
                struct File<'a> {
                    description: &'a str,
                    reference: &'a Conditions,
                    query: &'a Conditions,
                }
                let f = File { description: &p.description, reference: &p.reference, query: &p.query };
                print!("{}", toml::to_string(&f)?);
            }
            Ok(())
        }
    }
}
