//! `n2p cache stats|gc|cat|ply`: the artifact cache.

use std::path::PathBuf;

use anyhow::{Context, Result};
use n2p_engine::store::LockMode;

use super::{CacheSpec, exit, human_bytes, load_blob, open_store, parse_size};
use crate::output;
use n2p_kinds::ply_export::{PlyColourError, coloured_ply};

#[derive(clap::Subcommand)]
pub(crate) enum CacheCommand {
    /// Sizes and counts.
    Stats {
        #[arg(long)]
        json: bool,
    },
    /// Evict least-recently-used entries down to a size, keeping what each graph's latest run needs.
    Gc {
        /// Target size: bytes, or with a unit (500M, 10G, 1.5GiB).
        #[arg(long, value_name = "SIZE")]
        max_size: String,
    },
    /// Read every blob and action record back, removing what is corrupt (the next run recomputes it).
    Verify,
    /// Write an artifact's bytes to stdout.
    Cat { digest: String },
    /// Write a `point_cloud`, `features` (coloured by PCA) or `property_field` (coloured by value,
    /// or by material with --by-material) artifact as a binary PLY file (Open3D, MeshLab, CloudCompare).
    Ply {
        digest: String,
        /// The .ply file to write.
        out: PathBuf,
        /// Colour a property field by its most probable material instead of its value.
        #[arg(long)]
        by_material: bool,
    },
}

pub(crate) fn cache_command(cmd: CacheCommand, cache: CacheSpec) -> Result<u8> {
    match cmd {
        CacheCommand::Stats { json } => {
            let store = open_store(cache, LockMode::Shared)?;
            let s = store.stats()?;
            if json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            } else {
                println!("cache:    {}", s.location);
                if let Some(remote) = &s.remote {
                    println!("shared:   {remote} (the counts below are of the local copy)");
                }
                println!("blobs:    {} ({})", s.blobs, human_bytes(s.blob_bytes));
                println!("actions:  {} ({} recorded)", s.actions, s.recorded_actions);
                println!("runs:     {}", s.runs);
                println!("temp:     {} files ({})", s.temp_files, human_bytes(s.temp_bytes));
            }
            Ok(exit::OK)
        }
        CacheCommand::Verify => {
            let store = open_store(cache, LockMode::Shared)?;
            let r = store.verify()?;
            let removed = r.corrupt_blobs + r.corrupt_actions + r.orphaned_actions;
            println!(
                "checked {} blobs and {} action records in {}: {} corrupt blobs, {} corrupt and {} orphaned action records removed",
                r.blobs,
                r.actions,
                store.location(),
                r.corrupt_blobs,
                r.corrupt_actions,
                r.orphaned_actions
            );
            if r.foreign_actions > 0 {
                println!("{} action records written by another n2p version were kept (this one cannot read them)", r.foreign_actions);
            }
            if removed > 0 {
                println!("the next run recomputes what was removed");
            }
            Ok(exit::OK)
        }
        CacheCommand::Gc { max_size } => {
            let max = match parse_size(&max_size) {
                Some(m) => m,
                None => {
                    output::eprint_line(&format!("error: `{max_size}` is not a size; write e.g. 500M, 10G or 1.5GiB"));
                    return Ok(exit::GRAPH_ERROR);
                }
            };
            let store = open_store(cache, LockMode::Exclusive)?;
            let r = store.gc(max)?;
            println!(
                "removed {} blobs, {} actions, {} temp files: {} -> {} ({} protected by the latest runs)",
                r.blobs_removed,
                r.actions_removed,
                r.temp_removed,
                human_bytes(r.bytes_before),
                human_bytes(r.bytes_after),
                human_bytes(r.protected_bytes)
            );
            if let Some(remote) = store.stats()?.remote {
                println!("note: only the local copy was trimmed; {remote} is shared, so expire it with the bucket's own rules");
            }
            if r.bytes_after > max {
                println!("note: the latest runs need more than {}; nothing they need was removed", human_bytes(max));
            }
            Ok(exit::OK)
        }
        CacheCommand::Ply { digest, out, by_material } => {
            let (d, bytes) = match load_blob(cache, &digest)? {
                Ok(b) => b,
                Err(code) => return Ok(code),
            };
            let ply = match coloured_ply(d, bytes, by_material) {
                Ok(p) => p,
                Err(e @ PlyColourError::NotPoints(_)) => {
                    output::eprint_line(&format!("error: {e}"));
                    return Ok(exit::ERROR);
                }
                Err(e @ PlyColourError::Encode(_)) => return Err(anyhow::anyhow!("{e}")),
            };
            std::fs::write(&out, ply.bytes).with_context(|| format!("writing {}", out.display()))?;
            println!("wrote {} to {}", ply.description, out.display());
            Ok(exit::OK)
        }
        CacheCommand::Cat { digest } => {
            let (_, bytes) = match load_blob(cache, &digest)? {
                Ok(b) => b,
                Err(code) => return Ok(code),
            };
            use std::io::Write;
            std::io::stdout().write_all(&bytes)?;
            Ok(exit::OK)
        }
    }
}
