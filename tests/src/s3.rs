//! A real S3 wire-protocol server for the tests: moto (`moto[server]`, installed by
//! scripts/setup.sh into the Python environment `$N2P_PYTHON` names), started on a free port of
//! 127.0.0.1 and stopped when dropped. moto keeps its state in memory: an outage is simulated by
//! pausing the process (SIGSTOP), not by restarting it.

use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::harness::TestCommand;

/// Test credentials; the secret doubles as the planted secret that must appear nowhere.
pub const ACCESS_KEY: &str = "AKIAN2PTESTKEY";
pub const SECRET_KEY: &str = "n2p-planted-secret-7f3a9c1e";

pub struct S3Server {
    child: Child,
    pub endpoint: String,
    pub bucket: String,
    python: PathBuf,
}

fn python() -> PathBuf {
    let p = std::env::var_os("N2P_PYTHON").map(PathBuf::from).unwrap_or_else(|| {
        panic!("N2P_PYTHON is not set: run the tests through scripts/test.sh (or source scripts/setup.sh), which installs moto")
    });
    assert!(p.is_file(), "N2P_PYTHON={} does not exist: run scripts/setup.sh", p.display());
    p
}

impl S3Server {
    /// Starts moto and creates the bucket `bucket` (object_store does not create buckets).
    pub fn start(bucket: &str) -> Self {
        Self::launch(bucket, false)
    }

    /// As [`S3Server::start`], but every request after the bucket's creation must be signed
    /// with credentials moto knows, which the test keys are not: access is denied.
    pub fn start_denying(bucket: &str) -> Self {
        Self::launch(bucket, true)
    }

    fn launch(bucket: &str, deny: bool) -> Self {
        let python = python();
        let moto = python.with_file_name("moto_server");
        assert!(moto.is_file(), "{} is missing: run scripts/setup.sh (it installs moto[server])", moto.display());
        let port = TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).expect("a free port").port();
        let mut cmd = Command::new(&moto);
        if deny {
            // moto lets this many requests through unchecked (the bucket's creation), then
            // enforces IAM.
            cmd.env("INITIAL_NO_AUTH_ACTION_COUNT", "1");
        }
        let child = cmd
            .args(["-H", "127.0.0.1", "-p", &port.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("could not start {}: {e}", moto.display()));
        let server = Self { child, endpoint: format!("http://127.0.0.1:{port}"), bucket: bucket.to_string(), python };
        let deadline = Instant::now() + Duration::from_secs(30);
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(Instant::now() < deadline, "moto did not start listening on port {port} within 30 s");
            std::thread::sleep(Duration::from_millis(100));
        }
        server.boto(&format!("s3.create_bucket(Bucket={bucket:?})"));
        server
    }

    /// `s3://BUCKET/PREFIX`.
    pub fn url(&self, prefix: &str) -> String {
        format!("s3://{}/{prefix}", self.bucket)
    }

    /// The environment n2p reads its S3 settings and credentials from.
    pub fn env_pairs(&self) -> Vec<(&'static str, String)> {
        vec![
            ("AWS_ENDPOINT", self.endpoint.clone()),
            ("AWS_ALLOW_HTTP", "true".into()),
            ("AWS_REGION", "us-east-1".into()),
            ("AWS_ACCESS_KEY_ID", ACCESS_KEY.into()),
            ("AWS_SECRET_ACCESS_KEY", SECRET_KEY.into()),
        ]
    }

    pub fn apply(&self, mut cmd: TestCommand) -> TestCommand {
        for (k, v) in self.env_pairs() {
            cmd = cmd.env(k, v);
        }
        cmd
    }

    /// Runs a Python snippet with `s3` (a boto3 client for this server) in scope; returns stdout.
    pub fn boto(&self, code: &str) -> String {
        let script = format!(
            "import boto3, sys\ns3 = boto3.client('s3', endpoint_url={:?}, aws_access_key_id={ACCESS_KEY:?}, aws_secret_access_key={SECRET_KEY:?}, region_name='us-east-1')\n{code}\n",
            self.endpoint
        );
        let o = Command::new(&self.python).args(["-c", &script]).output().expect("running python");
        assert!(o.status.success(), "boto3 snippet failed:\n{code}\n{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// Every key in the bucket, sorted.
    pub fn keys(&self) -> Vec<String> {
        let out = self.boto(&format!(
            "p = s3.get_paginator('list_objects_v2')\nfor page in p.paginate(Bucket={:?}):\n    for o in page.get('Contents', []): print(o['Key'])",
            self.bucket
        ));
        let mut keys: Vec<String> = out.lines().map(String::from).collect();
        keys.sort();
        keys
    }

    pub fn get(&self, key: &str) -> Vec<u8> {
        let out = self.boto(&format!("sys.stdout.write(s3.get_object(Bucket={:?}, Key={key:?})['Body'].read().hex())", self.bucket));
        (0..out.len() / 2).map(|i| u8::from_str_radix(&out[2 * i..2 * i + 2], 16).expect("hex")).collect()
    }

    pub fn put(&self, key: &str, bytes: &[u8]) {
        let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        self.boto(&format!("s3.put_object(Bucket={:?}, Key={key:?}, Body=bytes.fromhex({hex:?}))", self.bucket));
    }

    fn signal(&self, sig: &str) {
        let ok = Command::new("kill").args([sig, &self.child.id().to_string()]).status().is_ok_and(|s| s.success());
        assert!(ok, "kill {sig} failed");
    }

    /// Freezes the server: connections are accepted by the kernel but never answered.
    pub fn pause(&self) {
        self.signal("-STOP");
    }

    pub fn resume(&self) {
        self.signal("-CONT");
    }
}

impl Drop for S3Server {
    fn drop(&mut self) {
        let _ = Command::new("kill").args(["-CONT", &self.child.id().to_string()]).status();
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
