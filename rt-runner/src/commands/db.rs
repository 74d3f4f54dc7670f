//! `rt-runner db import RUN_DIR... --db FILE`.

use std::path::PathBuf;

use crate::cli::exit::{Exit, ExitCode};

/// The results database.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: DbCommand,
}

#[derive(Debug, clap::Subcommand)]
enum DbCommand {
    /// Add run folders made outside a campaign (one transaction each).
    Import {
        /// Run folders (each with its report.json).
        #[arg(required = true)]
        run_dirs: Vec<PathBuf>,
        /// The database file (created when missing).
        #[arg(long)]
        db: PathBuf,
    },
}

/// Runs the subcommand.
pub fn main(a: &Args) -> Result<String, Exit> {
    match &a.command {
        DbCommand::Import { run_dirs, db } => {
            let mut d =
                rt_offline::db::Db::open(db).map_err(|e| Exit::new(ExitCode::Config, e.0))?;
            let mut text = String::new();
            for dir in run_dirs {
                if !dir.join("report.json").is_file() {
                    return Err(Exit::new(
                        ExitCode::Config,
                        format!("{}: no report.json (not a run folder)", dir.display()),
                    ));
                }
                let r = rt_offline::db::record_from_dir(dir);
                d.insert(&r).map_err(|e| Exit::new(ExitCode::Failed, e.0))?;
                text.push_str(&format!(
                    "imported {} ({}, {} KPIs)\n",
                    r.dir.display(),
                    r.status.name(),
                    r.kpis.len()
                ));
            }
            Ok(text)
        }
    }
}
