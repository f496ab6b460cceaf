//! How a run is shown: a live progress display on a terminal, plain lines otherwise, or NDJSON
//! events on stdout with `--json`.

use std::collections::HashMap;
use std::io::Write;
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use n2p_engine::events::{EVENT_SCHEMA_VERSION, Event, EventSink};

/// The live display, if any; the tracing writer prints around it.
pub static MULTI: OnceLock<MultiProgress> = OnceLock::new();

/// A progress bar on stderr, drawn only when stderr is a terminal.
pub fn stderr_bar(len: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    if !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    bar
}

/// Prints a line to stderr without tearing the progress display.
pub fn eprint_line(line: &str) {
    match MULTI.get() {
        Some(m) => m.suspend(|| eprintln!("{line}")),
        None => eprintln!("{line}"),
    }
}

/// A foreign string (a plugin's, a server's) made safe to print: control characters (CR, LF,
/// ANSI escapes) are shown escaped, so it cannot forge lines or drive the terminal.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// A tracing writer that goes around the progress display.
pub struct StderrAroundProgress;

impl Write for StderrAroundProgress {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match MULTI.get() {
            Some(m) => m.suspend(|| std::io::stderr().write_all(buf))?,
            None => std::io::stderr().write_all(buf)?,
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

pub struct Json {
    out: Mutex<std::io::Stdout>,
    last_progress: Mutex<HashMap<String, Instant>>,
}

impl Json {
    pub fn new() -> Self {
        Self { out: Mutex::new(std::io::stdout()), last_progress: Mutex::new(HashMap::new()) }
    }
}

impl EventSink for Json {
    fn event(&self, event: &Event) {
        // Progress is throttled to 10 events a second per node.
        if let Event::NodeProgress { node, done, total, .. } = event
            && done < total
        {
            let Ok(mut last) = self.last_progress.lock() else {
                return;
            };
            let now = Instant::now();
            if last.get(node).is_some_and(|t| now.duration_since(*t) < Duration::from_millis(100)) {
                return;
            }
            last.insert(node.clone(), now);
        }
        let mut value = match serde_json::to_value(event) {
            Ok(v) => v,
            Err(_) => return,
        };
        if let Some(obj) = value.as_object_mut() {
            obj.insert("schema".into(), EVENT_SCHEMA_VERSION.into());
        }
        if let Ok(mut out) = self.out.lock() {
            let _ = writeln!(out, "{value}");
            let _ = out.flush();
        }
    }
}

/// Human output on stderr: a progress display on a terminal, one line per event otherwise.
pub struct Human {
    live: Option<Live>,
    verbose_cached: bool,
}

struct Live {
    multi: MultiProgress,
    overall: ProgressBar,
    bars: Mutex<HashMap<String, ProgressBar>>,
}

impl Human {
    pub fn new(total_nodes: usize, show_cached: bool) -> Self {
        let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
        let live = tty.then(|| {
            let multi = MULTI.get_or_init(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr())).clone();
            let overall = multi.add(ProgressBar::new(total_nodes as u64));
            overall.set_style(
                ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} nodes {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            overall.enable_steady_tick(Duration::from_millis(120));
            Live { multi, overall, bars: Mutex::new(HashMap::new()) }
        });
        Self { live, verbose_cached: show_cached }
    }

    fn line(&self, s: &str) {
        match &self.live {
            Some(l) => l.multi.suspend(|| eprintln!("{s}")),
            None => eprintln!("{s}"),
        }
    }

    fn settle(&self, node: &str) {
        if let Some(l) = &self.live {
            l.overall.inc(1);
            if let Ok(mut bars) = l.bars.lock()
                && let Some(b) = bars.remove(node)
            {
                b.finish_and_clear();
                l.multi.remove(&b);
            }
        }
    }

    pub fn finish(&self) {
        if let Some(l) = &self.live {
            l.overall.finish_and_clear();
        }
    }
}

impl EventSink for Human {
    fn event(&self, event: &Event) {
        match event {
            Event::RunStarted { .. } | Event::RunFinished { .. } => {}
            Event::NodeCached { node, tier, .. } => {
                if self.verbose_cached {
                    let from = if *tier == n2p_engine::store::Tier::Remote { " (remote)" } else { "" };
                    self.line(&format!("  cached   {node}{from}"));
                }
                self.settle(node);
            }
            Event::NodeStarted { node, kind, reason, .. } => {
                self.line(&format!("  running  {node} ({kind}): {reason}"));
                if let Some(l) = &self.live {
                    let bar = l.multi.insert_before(&l.overall, ProgressBar::new_spinner());
                    bar.set_style(
                        ProgressStyle::with_template("  {spinner} {prefix} {wide_msg} [{elapsed}]")
                            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
                    );
                    bar.set_prefix(node.clone());
                    bar.enable_steady_tick(Duration::from_millis(120));
                    if let Ok(mut bars) = l.bars.lock() {
                        bars.insert(node.clone(), bar);
                    }
                }
            }
            Event::NodeProgress { node, done, total, message } => {
                if let Some(l) = &self.live
                    && let Ok(bars) = l.bars.lock()
                    && let Some(b) = bars.get(node)
                {
                    if *total > 0 {
                        b.set_message(format!("{message} {done}/{total}"));
                    } else {
                        b.set_message(message.clone());
                    }
                }
            }
            Event::NodeFinished { node, duration_ms, .. } => {
                self.line(&format!("  done     {node} in {}", human_ms(*duration_ms)));
                self.settle(node);
            }
            Event::NodeFailed { node, message, causes, help, retryable, .. } => {
                let tag = if *retryable { "retryable" } else { "FAILED" };
                self.line(&format!("  {tag:<8} {node}: {message}"));
                for cause in causes {
                    self.line(&format!("           caused by: {cause}"));
                }
                if let Some(h) = help {
                    self.line(&format!("           help: {h}"));
                }
                self.settle(node);
            }
            Event::NodeSkipped { node, because } => {
                self.line(&format!("  skipped  {node}: {because}"));
                self.settle(node);
            }
            Event::Warning { message } => self.line(&format!("warning: {message}")),
            Event::NodeNote { .. } => {}
        }
    }
}

pub fn human_ms(ms: u64) -> String {
    if ms < 1000 { format!("{ms} ms") } else { format!("{:.1} s", ms as f64 / 1000.0) }
}

#[cfg(test)]
mod tests {
    #[test]
    fn foreign_strings_cannot_forge_lines_or_drive_the_terminal() {
        assert_eq!(super::escape("ok\r\nerror: forged\u{1b}[2J"), "ok\\r\\nerror: forged\\u{1b}[2J");
        assert_eq!(super::escape("porosity 0.1.0 — ünïcode"), "porosity 0.1.0 — ünïcode");
    }
}
