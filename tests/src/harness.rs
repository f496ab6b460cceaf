//! A hermetic CLI harness in the style of ripgrep's: every test gets its own temp directory and
//! cache, runs the binary with a scrubbed environment, and a failed expectation prints the
//! command, its exit status, stdout and stderr.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

pub struct Dir {
    _tmp: tempfile::TempDir,
    pub root: PathBuf,
    pub cache: PathBuf,
    bin: PathBuf,
}

impl Dir {
    /// A fresh directory; `bin` is the binary under test (`env!("CARGO_BIN_EXE_n2p-test")`).
    pub fn new(name: &str, bin: impl AsRef<Path>) -> Self {
        let tmp = tempfile::Builder::new().prefix(&format!("n2p-{name}-")).tempdir().expect("creating a temp dir");
        let root = tmp.path().join("work");
        std::fs::create_dir_all(&root).expect("creating the work dir");
        let cache = tmp.path().join("cache");
        Self { root, cache, bin: bin.as_ref().to_path_buf(), _tmp: tmp }
    }

    /// The shipped `n2p` binary, next to the test binary in the target directory.
    pub fn shipped_binary(test_bin: impl AsRef<Path>) -> PathBuf {
        let p = test_bin.as_ref().with_file_name(format!("n2p{}", std::env::consts::EXE_SUFFIX));
        assert!(p.is_file(), "the shipped binary {} is not built; run `cargo build --workspace` first", p.display());
        p
    }

    pub fn create(&self, rel: &str, contents: &str) -> PathBuf {
        let p = self.root.join(rel);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent).expect("creating parent dirs");
        }
        std::fs::write(&p, contents).expect("writing a fixture");
        p
    }

    pub fn read(&self, rel: &str) -> String {
        std::fs::read_to_string(self.root.join(rel)).expect("reading a file")
    }

    /// A command for the binary under test, with `args`, in the work dir, scrubbed environment.
    pub fn cmd(&self, args: &[&str]) -> TestCommand {
        self.cmd_with(&self.bin, args)
    }

    pub fn cmd_with(&self, bin: &Path, args: &[&str]) -> TestCommand {
        let mut cmd = Command::new(bin);
        cmd.env_clear()
            .env("PATH", std::env::var_os("PATH").unwrap_or_default())
            .env("HOME", &self.root)
            .env("N2P_CACHE", &self.cache)
            .current_dir(&self.root)
            .args(args)
            .stdin(Stdio::null());
        TestCommand { cmd }
    }

    /// Every blob file in the cache.
    pub fn blobs(&self) -> Vec<PathBuf> {
        let mut out = Vec::new();
        walk(&self.cache.join("blobs"), &mut out);
        out.sort();
        out
    }
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            walk(&p, out);
        } else {
            out.push(p);
        }
    }
}

pub struct TestCommand {
    pub cmd: Command,
}

pub struct Ran {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
    description: String,
}

impl Ran {
    fn from_output(description: String, o: Output) -> Self {
        Self {
            code: o.status.code(),
            stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
            description,
        }
    }

    /// Everything about the run, for failure messages.
    pub fn dump(&self) -> String {
        let mut s = String::new();
        let _ = write!(
            s,
            "\n\ncommand: {}\nexit: {:?}\n--- stdout ---\n{}\n--- stderr ---\n{}\n",
            self.description, self.code, self.stdout, self.stderr
        );
        s
    }

    #[track_caller]
    pub fn assert_stdout_has(&self, needle: &str) -> &Self {
        assert!(self.stdout.contains(needle), "stdout lacks {needle:?}{}", self.dump());
        self
    }

    #[track_caller]
    pub fn assert_stderr_has(&self, needle: &str) -> &Self {
        assert!(self.stderr.contains(needle), "stderr lacks {needle:?}{}", self.dump());
        self
    }

    #[track_caller]
    pub fn assert_stderr_lacks(&self, needle: &str) -> &Self {
        assert!(!self.stderr.contains(needle), "stderr has {needle:?}{}", self.dump());
        self
    }

    /// NDJSON events (from `--json`) as values.
    pub fn events(&self) -> Vec<serde_json::Value> {
        self.stdout
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("bad NDJSON line {l:?}: {e}{}", self.dump())))
            .collect()
    }

    /// Ids of nodes with the given event (`node_started`, `node_cached`, ...), sorted.
    pub fn nodes_with(&self, event: &str) -> Vec<String> {
        let mut v: Vec<String> =
            self.events().iter().filter(|e| e["event"] == event).filter_map(|e| e["node"].as_str().map(String::from)).collect();
        v.sort();
        v
    }

    /// The `run_finished` summary.
    pub fn summary(&self) -> serde_json::Value {
        self.events()
            .into_iter()
            .find(|e| e["event"] == "run_finished")
            .map(|e| e["summary"].clone())
            .unwrap_or_else(|| panic!("no run_finished event{}", self.dump()))
    }
}

impl TestCommand {
    pub fn env(mut self, k: &str, v: impl AsRef<std::ffi::OsStr>) -> Self {
        self.cmd.env(k, v);
        self
    }

    /// Runs in `dir` instead of the work dir (for paths relative to where the user stands).
    pub fn current_dir(mut self, dir: impl AsRef<Path>) -> Self {
        self.cmd.current_dir(dir);
        self
    }

    fn describe(&self) -> String {
        let args: Vec<String> = self.cmd.get_args().map(|a| a.to_string_lossy().into_owned()).collect();
        format!("{} {}", self.cmd.get_program().to_string_lossy(), args.join(" "))
    }

    pub fn run(mut self) -> Ran {
        let d = self.describe();
        let o = self.cmd.output().unwrap_or_else(|e| panic!("could not run {d}: {e}"));
        Ran::from_output(d, o)
    }

    /// Runs and checks the exit code.
    #[track_caller]
    pub fn expect_code(self, code: i32) -> Ran {
        let r = self.run();
        assert_eq!(r.code, Some(code), "unexpected exit code{}", r.dump());
        r
    }

    #[track_caller]
    pub fn ok(self) -> Ran {
        self.expect_code(0)
    }

    /// Starts without waiting, capturing output.
    pub fn spawn(mut self) -> (Child, String) {
        let d = self.describe();
        let child = self.cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap_or_else(|e| panic!("could not start {d}: {e}"));
        (child, d)
    }
}

/// Waits for a spawned child and collects its output.
pub fn finish(child: Child, description: String) -> Ran {
    let o = child.wait_with_output().expect("waiting for the child");
    Ran::from_output(description, o)
}
