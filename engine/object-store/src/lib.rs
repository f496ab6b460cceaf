//! The shared cache in an object store, and [`open`]: one entry point from a `--cache` value (a
//! path, `file://`, `s3://`, `gs://` or `az://` URL) to a [`Store`].
//!
//! ```text
//! <prefix>/VERSION                 format marker, checked at open (also proves the bucket exists)
//! <prefix>/blobs/ab/<digest>       artifact bytes, named by their BLAKE3 digest
//! <prefix>/actions/ab/<key>.json   action records
//! ```
//!
//! The bucket holds only what machines can share ([`SharedStore`]); a local directory in front
//! of it ([`TieredStore`]) keeps locks, run records and a copy of what was read. Credentials come
//! from the environment (`object_store`'s `from_env` builders: the standard variables, web
//! identity, container and instance metadata) and never from the URL, so no location, message
//! or key can carry one.

mod errors;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use n2p_engine::Digest;
use n2p_engine::schema::Determinism;
use n2p_engine::store::{
    ActionRecord, LocalStore, LockMode, RecordError, RecordKey, SharedStore, Store, StoreError, TieredStore, TransferStats,
};
use object_store::path::Path as ObjectPath;
use object_store::{ObjectStore, ObjectStoreExt, ObjectStoreScheme, PutMode, PutOptions, PutPayload, RetryConfig};
use tracing::warn;

pub use errors::classify;

const FORMAT: &str = "n2p-cache 1";
/// How long one request may take before it counts as a timeout, unless `N2P_CACHE_TIMEOUT`
/// (seconds) says otherwise.
const DEFAULT_TIMEOUT_S: u64 = 30;
/// The most bytes an action record or the format marker may take; anything longer is not one.
const MAX_RECORD_BYTES: u64 = 16 << 20;
/// The most bytes a blob read without a recorded size may take (`n2p cache cat` of a digest).
const MAX_UNSIZED_BLOB_BYTES: u64 = 64 << 30;
/// The fleet's secret for signing action records (docs/caching.md, "Who decides a result").
pub const SECRET_VARIABLE: &str = "N2P_CACHE_SECRET";

/// How many bytes a read may take.
#[derive(Clone, Copy)]
enum Limit {
    /// The blob's size in the record that names it: a longer object is not that blob.
    Recorded(u64),
    /// A bound on what a well-formed object of its kind could hold.
    AtMost(u64),
}

/// Where a `--cache` value points.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CacheLocation {
    Local(PathBuf),
    /// An object-store URL, without credentials.
    Remote(String),
}

impl CacheLocation {
    /// A plain path or `file://` URL is local; `s3://`, `s3a://`, `gs://`, `az://`, `abfs://` and
    /// `abfss://` are remote; any other scheme, or credentials in the URL, is refused.
    pub fn parse(value: &str) -> Result<Self, StoreError> {
        let Some((scheme, _)) = value.split_once("://") else {
            return Ok(Self::Local(PathBuf::from(value)));
        };
        let bad = |why: &str| StoreError::BadUrl { url: redacted(value), why: why.to_string() };
        let url = url::Url::parse(value).map_err(|e| bad(&e.to_string()))?;
        if !url.username().is_empty() || url.password().is_some() {
            return Err(bad(
                "credentials do not belong in the cache URL (it is shown in messages and run records); set them in the environment (AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY, or a role)",
            ));
        }
        match scheme.to_ascii_lowercase().as_str() {
            "file" => url.to_file_path().map(Self::Local).map_err(|()| bad("not a local file path")),
            "s3" | "s3a" | "gs" | "az" | "abfs" | "abfss" => {
                if url.host_str().is_none_or(str::is_empty) {
                    return Err(bad("no bucket: write s3://BUCKET/PREFIX"));
                }
                Ok(Self::Remote(url.to_string().trim_end_matches('/').to_string()))
            }
            _ => Err(bad("unsupported scheme: use a directory, file://, s3://, gs:// or az://")),
        }
    }
}

/// The URL with any userinfo cut out, for messages about a URL that was refused.
fn redacted(value: &str) -> String {
    match value.split_once("://") {
        Some((scheme, rest)) => {
            let (authority, path) = rest.split_once('/').map_or((rest, ""), |(a, p)| (a, p));
            let host = authority.rsplit_once('@').map_or(authority, |(_, h)| h);
            format!("{scheme}://{host}/{path}")
        }
        None => value.to_string(),
    }
}

/// Opens the cache at `location`. A remote one gets `front` as its local directory.
pub fn open(location: &CacheLocation, front: &Path, mode: LockMode) -> Result<Box<dyn Store>, StoreError> {
    match location {
        CacheLocation::Local(dir) => Ok(Box::new(LocalStore::open(dir, mode)?)),
        CacheLocation::Remote(url) => {
            let remote = ObjectStoreBackend::open(url)?;
            let local = LocalStore::open(front, mode)?;
            Ok(Box::new(TieredStore::new(local, Box::new(remote))))
        }
    }
}

#[derive(Default)]
struct Counters {
    uploaded_bytes: AtomicU64,
    uploaded_objects: AtomicU64,
    downloaded_bytes: AtomicU64,
    downloaded_objects: AtomicU64,
    lookups: AtomicU64,
    /// Distinct records skipped (one is looked up more than once in a run).
    skipped_records: std::sync::Mutex<std::collections::BTreeSet<Digest>>,
    request_micros: AtomicU64,
    requests: AtomicU64,
}

/// Blobs and action records in a bucket.
pub struct ObjectStoreBackend {
    store: Box<dyn ObjectStore>,
    prefix: ObjectPath,
    location: String,
    bucket: String,
    timeout_s: u64,
    runtime: tokio::runtime::Runtime,
    counters: Counters,
    /// Set once the backend refused a conditional create.
    no_conditional_put: AtomicBool,
    /// Signs the records this machine writes and refuses unsigned ones, when the fleet has a secret.
    signer: Option<RecordKey>,
}

impl ObjectStoreBackend {
    pub fn open(url: &str) -> Result<Self, StoreError> {
        // reqwest is built without a default TLS provider; use ring, as the rest of n2p does.
        #[allow(deprecated)]
        let _ = rustls::crypto::ring::default_provider().install_default();
        let bad = |why: String| StoreError::BadUrl { url: url.to_string(), why };
        let parsed = url::Url::parse(url).map_err(|e| bad(e.to_string()))?;
        let (scheme, prefix) = ObjectStoreScheme::parse(&parsed).map_err(|e| bad(e.to_string()))?;
        let prefix = ObjectPath::parse(prefix).map_err(|e| bad(e.to_string()))?;
        let bucket = parsed.host_str().unwrap_or_default().to_string();
        let signer = match std::env::var(SECRET_VARIABLE) {
            Ok(secret) if !secret.is_empty() => Some(RecordKey::from_secret(&secret).ok_or_else(|| StoreError::Remote {
                location: url.to_string(),
                detail: format!("{SECRET_VARIABLE} is set but shorter than {} bytes; use a long random secret", RecordKey::MIN_SECRET),
            })?),
            _ => None,
        };
        let timeout_s = std::env::var("N2P_CACHE_TIMEOUT").ok().and_then(|v| v.trim().parse().ok()).unwrap_or(DEFAULT_TIMEOUT_S).max(1);
        let timeout = format!("{timeout_s}s");
        // A few quick retries within one timeout's span: an outage longer than that fails the
        // run with the retryable exit code instead of hanging it.
        let retry = RetryConfig { max_retries: 3, retry_timeout: Duration::from_secs(timeout_s), ..Default::default() };
        use object_store::ClientConfigKey as C;
        // The three builders share a shape but no trait: credentials and settings from the
        // environment, the URL, then n2p's retry and timeouts.
        macro_rules! build {
            ($builder:ty, $key:ident) => {{
                let b = <$builder>::from_env()
                    .with_url(url)
                    .with_retry(retry)
                    .with_config($key::Client(C::Timeout), &timeout)
                    .with_config($key::Client(C::ConnectTimeout), &timeout);
                Box::new(b.build().map_err(|e| bad(e.to_string()))?)
            }};
        }
        use object_store::aws::{AmazonS3Builder, AmazonS3ConfigKey};
        use object_store::azure::{AzureConfigKey, MicrosoftAzureBuilder};
        use object_store::gcp::{GoogleCloudStorageBuilder, GoogleConfigKey};
        let store: Box<dyn ObjectStore> = match scheme {
            ObjectStoreScheme::AmazonS3 => build!(AmazonS3Builder, AmazonS3ConfigKey),
            ObjectStoreScheme::GoogleCloudStorage => build!(GoogleCloudStorageBuilder, GoogleConfigKey),
            ObjectStoreScheme::MicrosoftAzure => build!(MicrosoftAzureBuilder, AzureConfigKey),
            other => return Err(bad(format!("{other:?} is not an object store n2p can share a cache in"))),
        };
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("n2p-object-store")
            .enable_all()
            .build()
            .map_err(|e| StoreError::Remote { location: url.to_string(), detail: format!("starting the I/O runtime: {e}") })?;
        let backend = Self {
            store,
            prefix,
            location: url.to_string(),
            bucket,
            timeout_s,
            runtime,
            counters: Counters::default(),
            no_conditional_put: AtomicBool::new(false),
            signer,
        };
        backend.check_format()?;
        Ok(backend)
    }

    fn path(&self, parts: &[&str]) -> ObjectPath {
        parts.iter().fold(self.prefix.clone(), |p, part| p.clone().join(*part))
    }

    fn blob_path(&self, d: &Digest) -> ObjectPath {
        let hex = d.hex();
        self.path(&["blobs", &hex[..2], &hex])
    }

    fn action_path(&self, key: &Digest) -> ObjectPath {
        let hex = key.hex();
        self.path(&["actions", &hex[..2], &format!("{hex}.json")])
    }

    fn error(&self, e: object_store::Error) -> StoreError {
        classify(&self.location, &self.bucket, self.timeout_s, &e)
    }

    /// Runs one request, timing it.
    fn request<T>(&self, fut: impl Future<Output = T>) -> T {
        let started = Instant::now();
        let out = self.runtime.block_on(fut);
        self.counters.request_micros.fetch_add(started.elapsed().as_micros() as u64, Ordering::Relaxed);
        self.counters.requests.fetch_add(1, Ordering::Relaxed);
        out
    }

    /// The object's bytes, refused unread if it is longer than `max`, so a planted object cannot
    /// make a reader download without bound. `Limit::Recorded` (a blob's size in its record):
    /// a longer object cannot be that blob, so it is damage and deleted.
    fn get(&self, path: &ObjectPath, max: Limit) -> Result<Option<Vec<u8>>, StoreError> {
        let (max, recorded) = match max {
            Limit::Recorded(n) => (n, true),
            Limit::AtMost(n) => (n, false),
        };
        let r = self.request(async {
            let r = self.store.get(path).await?;
            if r.meta.size > max {
                return Ok(Err(r.meta.size));
            }
            r.bytes().await.map(Ok)
        });
        match r {
            Ok(Err(size)) => {
                warn!("{} in {} holds {size} bytes, more than the {max} expected; not reading it", path, self.location);
                if recorded {
                    self.delete(path);
                }
                Ok(None)
            }
            Ok(Ok(bytes)) => {
                self.counters.downloaded_bytes.fetch_add(bytes.len() as u64, Ordering::Relaxed);
                self.counters.downloaded_objects.fetch_add(1, Ordering::Relaxed);
                Ok(Some(bytes.to_vec()))
            }
            Err(object_store::Error::NotFound { .. }) => {
                self.counters.lookups.fetch_add(1, Ordering::Relaxed);
                Ok(None)
            }
            Err(e) => Err(self.error(e)),
        }
    }

    fn exists(&self, path: &ObjectPath) -> Result<bool, StoreError> {
        self.counters.lookups.fetch_add(1, Ordering::Relaxed);
        match self.request(self.store.head(path)) {
            Ok(_) => Ok(true),
            Err(object_store::Error::NotFound { .. }) => Ok(false),
            Err(e) => Err(self.error(e)),
        }
    }

    /// Writes `bytes`; with `create_only`, leaves an existing object alone and says so.
    fn put(&self, path: &ObjectPath, bytes: Vec<u8>, create_only: bool) -> Result<bool, StoreError> {
        self.put_payload(path, PutPayload::from(bytes), create_only)
    }

    fn put_payload(&self, path: &ObjectPath, payload: PutPayload, create_only: bool) -> Result<bool, StoreError> {
        if create_only && self.no_conditional_put.load(Ordering::Relaxed) {
            return self.put_if_absent(path, payload);
        }
        let len = payload.content_length() as u64;
        let create = create_only;
        let opts = PutOptions { mode: if create { PutMode::Create } else { PutMode::Overwrite }, ..Default::default() };
        match self.request(self.store.put_opts(path, payload.clone(), opts)) {
            Ok(_) => {
                self.counters.uploaded_bytes.fetch_add(len, Ordering::Relaxed);
                self.counters.uploaded_objects.fetch_add(1, Ordering::Relaxed);
                Ok(true)
            }
            Err(object_store::Error::AlreadyExists { .. } | object_store::Error::Precondition { .. }) if create => Ok(false),
            Err(object_store::Error::NotImplemented { .. } | object_store::Error::NotSupported { .. }) if create => {
                // The backend cannot create conditionally (for example AWS_CONDITIONAL_PUT=disabled):
                // look, then write. Two writers within one round trip may then both write; the
                // last one stands in the bucket, and each keeps its own reply for its run.
                if !self.no_conditional_put.swap(true, Ordering::Relaxed) {
                    warn!(
                        "{} cannot create objects conditionally; recorded replies are first-writer-wins only between runs",
                        self.location
                    );
                }
                self.put_payload(path, payload, true)
            }
            Err(e) => Err(self.error(e)),
        }
    }

    /// `create_only` without a conditional put: look, then write.
    fn put_if_absent(&self, path: &ObjectPath, payload: PutPayload) -> Result<bool, StoreError> {
        if self.exists(path)? {
            return Ok(false);
        }
        self.put_payload(path, payload, false)
    }

    /// The blob's bytes if present and intact; a corrupt one is deleted and a miss.
    fn read_blob(&self, digest: &Digest, limit: Limit) -> Result<Option<Vec<u8>>, StoreError> {
        let path = self.blob_path(digest);
        let Some(bytes) = self.get(&path, limit)? else {
            return Ok(None);
        };
        let actual = Digest::of_large(&bytes);
        if actual != *digest {
            warn!(
                "corrupt blob {} in {} ({} bytes hash to {}); discarding it and recomputing",
                digest.short(),
                self.location,
                bytes.len(),
                actual.short()
            );
            self.delete(&path);
            return Ok(None);
        }
        Ok(Some(bytes))
    }

    /// The record under `key`, or why it is unusable. Only damage (bytes that do not match their
    /// own check) is deleted; another version's record, or an unsigned one, is skipped and counted.
    fn read_action(&self, key: &Digest) -> Result<Option<Result<ActionRecord, RecordError>>, StoreError> {
        let path = self.action_path(key);
        let Some(bytes) = self.get(&path, Limit::AtMost(MAX_RECORD_BYTES))? else {
            return Ok(None);
        };
        let read = ActionRecord::open(&bytes, key, self.signer.as_ref());
        match &read {
            Ok(_) => {}
            Err(e @ RecordError::Damaged(_)) => {
                warn!("corrupt action record {} in {}: {e}; discarding it", key.short(), self.location);
                self.delete(&path);
            }
            Err(e) => {
                if self.counters.skipped_records.lock().unwrap_or_else(std::sync::PoisonError::into_inner).insert(*key) {
                    warn!("action record {} in {} skipped: {e}", key.short(), self.location);
                }
            }
        }
        Ok(Some(read))
    }

    fn delete(&self, path: &ObjectPath) {
        // Best effort: a corrupt object that stays is found corrupt again and overwritten.
        let _ = self.request(self.store.delete(path));
    }

    /// Reads the format marker, writing it into a new prefix. The first request of a run, so
    /// a missing bucket, denied access or an unreachable endpoint is reported before any work.
    fn check_format(&self) -> Result<(), StoreError> {
        let path = self.path(&["VERSION"]);
        match self.get(&path, Limit::AtMost(MAX_RECORD_BYTES))? {
            Some(found) if String::from_utf8_lossy(&found).trim() == FORMAT => Ok(()),
            Some(found) => Err(StoreError::Incompatible {
                path: self.location.clone(),
                found: String::from_utf8_lossy(&found).trim().chars().take(60).collect(),
            }),
            None => self.put(&path, FORMAT.as_bytes().to_vec(), false).map(drop),
        }
    }
}

impl SharedStore for ObjectStoreBackend {
    fn location(&self) -> String {
        self.location.clone()
    }

    fn get_blob(&self, digest: &Digest) -> Result<Option<Vec<u8>>, StoreError> {
        self.read_blob(digest, Limit::AtMost(MAX_UNSIZED_BLOB_BYTES))
    }

    fn get_blob_sized(&self, digest: &Digest, size: u64) -> Result<Option<Vec<u8>>, StoreError> {
        self.read_blob(digest, Limit::Recorded(size))
    }

    fn has_blob(&self, digest: &Digest) -> Result<bool, StoreError> {
        self.exists(&self.blob_path(digest))
    }

    fn put_blob(&self, bytes: &[u8]) -> Result<Digest, StoreError> {
        let digest = Digest::of_large(bytes);
        let path = self.blob_path(&digest);
        // Same name, same bytes: an object already there need not be sent again.
        if !self.exists(&path)? {
            self.put(&path, bytes.to_vec(), false)?;
        }
        Ok(digest)
    }

    fn get_action(&self, key: &Digest) -> Result<Option<ActionRecord>, StoreError> {
        Ok(self.read_action(key)?.and_then(Result::ok))
    }

    fn put_action(&self, record: &ActionRecord, replace: bool) -> Result<ActionRecord, StoreError> {
        let path = self.action_path(&record.key);
        let bytes = record
            .seal(self.signer.as_ref())
            .map_err(|e| StoreError::Remote { location: self.location.clone(), detail: format!("encoding an action record: {e}") })?;
        if replace {
            self.put(&path, bytes, false)?;
            return Ok(record.clone());
        }
        // A conditional create: a recorded reply (an LLM's, a plugin's) is first-writer-wins, so
        // two workers that asked at once both keep the one that landed first; and a record
        // another n2p version wrote is never overwritten.
        if self.put(&path, bytes.clone(), true)? {
            return Ok(record.clone());
        }
        match self.read_action(&record.key)? {
            Some(Ok(standing)) if record.determinism == Determinism::Recorded => Ok(standing),
            // Another version's: it stays for that version, and this run keeps its own result.
            Some(Err(RecordError::Foreign(_))) => Ok(record.clone()),
            // Ours replaces a pure result (it ran because that one's outputs were gone), damage,
            // an unsigned record where the fleet signs, or one removed meanwhile.
            _ => {
                self.put(&path, bytes, false)?;
                Ok(record.clone())
            }
        }
    }

    fn transfer(&self) -> Option<TransferStats> {
        let c = &self.counters;
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        Some(TransferStats {
            location: self.location.clone(),
            uploaded_bytes: get(&c.uploaded_bytes),
            uploaded_objects: get(&c.uploaded_objects),
            downloaded_bytes: get(&c.downloaded_bytes),
            downloaded_objects: get(&c.downloaded_objects),
            lookups: get(&c.lookups),
            skipped_records: c.skipped_records.lock().unwrap_or_else(std::sync::PoisonError::into_inner).len() as u64,
            request_micros: get(&c.request_micros),
            requests: get(&c.requests),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cache_values_parse_into_locations() {
        assert_eq!(CacheLocation::parse("/tmp/c").expect("path"), CacheLocation::Local("/tmp/c".into()));
        assert_eq!(CacheLocation::parse("rel/dir").expect("path"), CacheLocation::Local("rel/dir".into()));
        assert_eq!(CacheLocation::parse("file:///tmp/c").expect("file"), CacheLocation::Local("/tmp/c".into()));
        assert_eq!(CacheLocation::parse("s3://bucket/some/prefix/").expect("s3"), CacheLocation::Remote("s3://bucket/some/prefix".into()));
        assert_eq!(CacheLocation::parse("gs://b").expect("gs"), CacheLocation::Remote("gs://b".into()));
        assert!(matches!(CacheLocation::parse("ftp://host/x"), Err(StoreError::BadUrl { .. })));
        assert!(matches!(CacheLocation::parse("s3:///nobucket"), Err(StoreError::BadUrl { .. })));
    }

    #[test]
    fn credentials_in_the_url_are_refused_without_being_repeated() {
        let e = CacheLocation::parse("s3://AKIDEXAMPLE:hunter2-secret@bucket/p").expect_err("refused");
        let msg = e.to_string();
        assert!(msg.contains("credentials do not belong"), "{msg}");
        assert!(!msg.contains("hunter2") && !msg.contains("AKIDEXAMPLE"), "{msg}");
    }
}
