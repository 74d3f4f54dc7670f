//! `rt-runner db import RUN_DIR... --db FILE`: each folder by its canonical path, its
//! `report.json` checked before anything is written.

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
            // Every folder is read before the database is touched: one bad folder imports
            // nothing.
            let records = run_dirs
                .iter()
                .map(|dir| rt_offline::db::record_for_import(dir))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| Exit::new(ExitCode::Config, e.0))?;
            let mut d =
                rt_offline::db::Db::open(db).map_err(|e| Exit::new(ExitCode::Config, e.0))?;
            let mut text = String::new();
            for r in &records {
                d.insert(r).map_err(|e| Exit::new(ExitCode::Failed, e.0))?;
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
