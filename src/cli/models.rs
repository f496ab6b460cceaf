//! `n2p models list|fetch|verify|path`: the CLIP models on disk.

use anyhow::Result;

use super::exit;
use crate::output;

#[derive(clap::Subcommand)]
pub(crate) enum ModelsCommand {
    /// The known models, their size and whether they are fetched.
    List,
    /// Download a model's files (resumable, checked against their sha256).
    Fetch { name: String },
    /// Check the fetched files of one model, or of every model, against their sizes and sha256.
    Verify { name: Option<String> },
    /// Print the directory a model's files live in (for local exports).
    Path { name: String },
}

struct FetchBar(indicatif::ProgressBar);

impl n2p_clip::models::FetchProgress for FetchBar {
    fn progress(&self, file: &str, done: u64, total: u64) {
        if self.0.length() != Some(total) {
            self.0.set_length(total);
        }
        self.0.set_message(file.to_string());
        self.0.set_position(done);
    }
}

pub(crate) fn models_command(cmd: ModelsCommand) -> Result<u8> {
    use n2p_clip::models::{self, FileState};
    let fail = |e: models::ModelError| {
        output::eprint_line(&format!("error: {e}"));
        Ok(exit::ERROR)
    };
    match cmd {
        ModelsCommand::List => {
            let all = match models::registry() {
                Ok(a) => a,
                Err(e) => return fail(e),
            };
            println!("models in {}", models::store_dir().display());
            for m in &all {
                let size: u64 = m.files.iter().map(|f| f.size).sum();
                let state = if m.files.is_empty() {
                    if models::resolve(&m.name).is_ok() { "exported".to_string() } else { "export only".to_string() }
                } else {
                    let present = m.files.iter().filter(|f| models::model_dir(&m.name).join(&f.file).is_file()).count();
                    if present == m.files.len() { "fetched".into() } else { format!("{present}/{} files", m.files.len()) }
                };
                let size = if size > 0 { format!("{:.0} MB", size as f64 / 1e6) } else { "-".into() };
                println!("  {:<34} {:>4}-d {:>8}  {:<12} {}", m.name, m.embed_dim, size, state, m.description);
            }
            Ok(exit::OK)
        }
        ModelsCommand::Fetch { name } => {
            let spec = match models::find(&name) {
                Ok(s) => s,
                Err(e) => return fail(e),
            };
            let bar = output::stderr_bar(0);
            bar.set_style(
                indicatif::ProgressStyle::with_template("{msg:>12} [{bar:30}] {bytes}/{total_bytes} {bytes_per_sec} eta {eta}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            let r = models::fetch(&spec, &FetchBar(bar.clone()));
            bar.finish_and_clear();
            match r {
                Ok(dir) => {
                    println!("{} is in {} (verified)", spec.name, dir.display());
                    Ok(exit::OK)
                }
                Err(e) => fail(e),
            }
        }
        ModelsCommand::Verify { name } => {
            let all = match name.as_deref().map(models::find).transpose() {
                Ok(Some(one)) => vec![one],
                Ok(None) => match models::registry() {
                    Ok(a) => a,
                    Err(e) => return fail(e),
                },
                Err(e) => return fail(e),
            };
            let mut bad = false;
            for m in &all {
                let states = match models::verify(m) {
                    Ok(s) => s,
                    Err(e) => return fail(e),
                };
                for (f, st) in states {
                    let line = match st {
                        FileState::Ok => "ok".to_string(),
                        FileState::Missing => "not fetched".to_string(),
                        FileState::Partial(n) => format!("partial ({n} of {} bytes; `n2p models fetch` resumes)", f.size),
                        FileState::Corrupt(why) => {
                            bad = true;
                            format!("CORRUPT: {why} (delete it and fetch again)")
                        }
                    };
                    println!("{} {}: {line}", m.name, f.file);
                }
            }
            Ok(if bad { exit::ERROR } else { exit::OK })
        }
        ModelsCommand::Path { name } => {
            match models::find(&name) {
                Ok(m) => println!("{}", models::model_dir(&m.name).display()),
                Err(e) => return fail(e),
            }
            Ok(exit::OK)
        }
    }
}
