//! The run file (TOML) of a run across several hosts: the hosts, their Zenoh endpoints, how many
//! islands and sim-workers each runs, the link lease, how long a host may be unreachable, and
//! the TLS material. `selfplan plan --cluster RUN.toml` and `selfplan agent RUN.toml --host NAME`
//! read the same file. Loading checks everything it can without the network and names the file,
//! key, value and what is allowed.
//!
//! ```toml
//! lease_ms = 2000          # a host that stops answering is noticed within this (Zenoh lease)
//! grace_s = 30             # how long it may stay unreachable before its islands are given up
//! [tls]                    # paths relative to this file
//! ca = "certs/ca.pem"
//! run_key = "certs/run.key"   # the run's shared key: every message between hosts is tagged with it
//! [[host]]                 # the first host runs the coordinator
//! name = "ground-0"
//! endpoint = "quic/10.0.0.1:7447"
//! islands = 2
//! workers = 2
//! cert = "certs/ground-0.pem"
//! key = "certs/ground-0.key"
//! ```
//!
//! Islands are numbered across hosts in file order: the first host's are 0, 1, ..., the next
//! host's follow. The topology and migration settings are the scenario's (or the plan's flags).

use crate::limits::{MAX_DEADLINE_S, MAX_ISLANDS, MAX_LEASE_MS, MAX_WORKERS, MIN_LEASE_MS};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Why a run file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RunFileError {
    #[error("cannot read run file {path}: {source}")]
    Read {
        path: PathBuf,
        source: crate::formats::files::InputError,
    },
    #[error("run file {path}: {detail}")]
    Parse { path: PathBuf, detail: String },
    #[error("run file {path}: {key} = {value}: {allowed}")]
    Value {
        path: PathBuf,
        key: String,
        value: String,
        allowed: String,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRunFile {
    #[serde(default = "default_lease_ms")]
    lease_ms: u64,
    #[serde(default = "default_grace_s")]
    grace_s: f64,
    tls: Option<RawTls>,
    /// Plain TCP without authentication: only for a network nobody else reaches.
    #[serde(default)]
    insecure: bool,
    #[serde(default, rename = "host")]
    hosts: Vec<RawHost>,
}

fn default_lease_ms() -> u64 {
    2000
}

fn default_grace_s() -> f64 {
    30.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTls {
    ca: PathBuf,
    /// The run's shared key (64 hex digits), see [`crate::formats::runkey`].
    run_key: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHost {
    name: String,
    endpoint: String,
    islands: u32,
    workers: u32,
    cert: Option<PathBuf>,
    key: Option<PathBuf>,
}

/// One host of the run.
#[derive(Debug, Clone, PartialEq)]
pub struct HostEntry {
    pub name: String,
    /// Where its Zenoh peer listens and the others connect: `quic/ADDR:PORT` (or `tcp/...` when
    /// the run file says `insecure = true`).
    pub endpoint: String,
    /// Its islands: `first..first + islands`.
    pub first_island: u32,
    pub islands: u32,
    pub workers: u32,
    /// Its certificate and private key (PEM), signed by the run's CA.
    pub tls: Option<HostTls>,
}

/// A host's TLS identity.
#[derive(Debug, Clone, PartialEq)]
pub struct HostTls {
    pub ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
}

impl HostEntry {
    pub fn island_ids(&self) -> std::ops::Range<u32> {
        self.first_island..self.first_island + self.islands
    }
}

/// A loaded, checked run file.
#[derive(Debug, Clone, PartialEq)]
pub struct RunFile {
    pub path: PathBuf,
    pub lease_ms: u64,
    pub grace_s: f64,
    pub hosts: Vec<HostEntry>,
    /// The run's shared key file ([`crate::formats::runkey`]); `None` only with `insecure = true`.
    pub run_key: Option<PathBuf>,
}

impl RunFile {
    pub fn load(path: &Path) -> Result<RunFile, RunFileError> {
        let text =
            crate::formats::files::read_input_text(path, crate::formats::files::FileKind::RunFile)
                .map_err(|source| RunFileError::Read {
                    path: path.to_path_buf(),
                    source,
                })?;
        RunFile::parse(&text, path)
    }

    /// Parses `text`, read from `path` (TLS paths are relative to its directory).
    pub fn parse(text: &str, path: &Path) -> Result<RunFile, RunFileError> {
        let raw: RawRunFile = toml::from_str(text).map_err(|e| RunFileError::Parse {
            path: path.to_path_buf(),
            detail: e.to_string(),
        })?;
        let bad = |key: &str, value: &dyn std::fmt::Display, allowed: &str| RunFileError::Value {
            path: path.to_path_buf(),
            key: key.to_string(),
            value: value.to_string(),
            allowed: allowed.to_string(),
        };
        if !(MIN_LEASE_MS..=MAX_LEASE_MS).contains(&raw.lease_ms) {
            return Err(bad(
                "lease_ms",
                &raw.lease_ms,
                &format!("{MIN_LEASE_MS} to {MAX_LEASE_MS} milliseconds"),
            ));
        }
        if !(raw.grace_s.is_finite() && raw.grace_s >= 0.0 && raw.grace_s <= MAX_DEADLINE_S) {
            return Err(bad(
                "grace_s",
                &raw.grace_s,
                &format!("0 to {MAX_DEADLINE_S} seconds"),
            ));
        }
        if raw.hosts.is_empty() {
            return Err(bad("host", &"(none)", "at least one [[host]]"));
        }
        let base = path.parent().unwrap_or(Path::new("."));
        let rel = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        };
        if raw.tls.is_none() && !raw.insecure {
            return Err(bad(
                "tls",
                &"(missing)",
                "a [tls] table with the run's CA (or insecure = true for a closed network)",
            ));
        }
        let run_key = match &raw.tls {
            Some(t) => match &t.run_key {
                Some(k) => Some(rel(k)),
                None => {
                    return Err(bad(
                        "tls.run_key",
                        &"(missing)",
                        "the run's shared key file (deploy/make-certs.sh writes run.key beside the certificates)",
                    ));
                }
            },
            None => None,
        };
        let mut hosts: Vec<HostEntry> = Vec::new();
        let mut next_island = 0u32;
        for (k, h) in raw.hosts.iter().enumerate() {
            let key = |f: &str| format!("host[{k}].{f}");
            let name_ok = (1..=64).contains(&h.name.len())
                && h.name
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
            if !name_ok {
                return Err(bad(
                    &key("name"),
                    &format!("{:?}", h.name),
                    "1 to 64 letters, digits, '-' or '_'",
                ));
            }
            if hosts.iter().any(|o| o.name == h.name) {
                return Err(bad(&key("name"), &h.name, "a name no other host has"));
            }
            let scheme = h.endpoint.split_once('/').map(|(s, _)| s);
            let tls_scheme = scheme == Some("quic");
            let ok_scheme = tls_scheme || (raw.insecure && scheme == Some("tcp"));
            let addr_ok = h
                .endpoint
                .split_once('/')
                .and_then(|(_, a)| a.rsplit_once(':'))
                .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok());
            if !ok_scheme || !addr_ok {
                return Err(bad(
                    &key("endpoint"),
                    &h.endpoint,
                    if raw.insecure {
                        "quic/ADDRESS:PORT or tcp/ADDRESS:PORT"
                    } else {
                        "quic/ADDRESS:PORT (tcp/ needs insecure = true)"
                    },
                ));
            }
            if hosts.iter().any(|o| o.endpoint == h.endpoint) {
                return Err(bad(
                    &key("endpoint"),
                    &h.endpoint,
                    "an endpoint no other host has",
                ));
            }
            if h.islands > MAX_ISLANDS {
                return Err(bad(
                    &key("islands"),
                    &h.islands,
                    &format!("0 to {MAX_ISLANDS}"),
                ));
            }
            if k == 0 && h.islands == 0 && raw.hosts.len() == 1 {
                return Err(bad(
                    &key("islands"),
                    &h.islands,
                    "at least 1 island in the run",
                ));
            }
            if !(1..=MAX_WORKERS).contains(&h.workers) && h.islands > 0 {
                return Err(bad(
                    &key("workers"),
                    &h.workers,
                    &format!("1 to {MAX_WORKERS} for a host with islands"),
                ));
            }
            let tls = match &raw.tls {
                Some(t) if tls_scheme => {
                    let (Some(cert), Some(key_path)) = (&h.cert, &h.key) else {
                        return Err(bad(
                            &key("cert"),
                            &"(missing)",
                            "cert and key (PEM) for every quic/ host",
                        ));
                    };
                    Some(HostTls {
                        ca: rel(&t.ca),
                        cert: rel(cert),
                        key: rel(key_path),
                    })
                }
                Some(_) | None => {
                    if tls_scheme {
                        return Err(bad(
                            "tls",
                            &"(missing)",
                            "a [tls] table for quic/ endpoints",
                        ));
                    }
                    None
                }
            };
            hosts.push(HostEntry {
                name: h.name.clone(),
                endpoint: h.endpoint.clone(),
                first_island: next_island,
                islands: h.islands,
                workers: h.workers,
                tls,
            });
            next_island += h.islands;
        }
        if next_island == 0 {
            return Err(bad("host.islands", &0, "at least 1 island in the run"));
        }
        if next_island > MAX_ISLANDS {
            return Err(bad(
                "host.islands",
                &next_island,
                &format!("at most {MAX_ISLANDS} islands over all hosts"),
            ));
        }
        Ok(RunFile {
            path: path.to_path_buf(),
            lease_ms: raw.lease_ms,
            grace_s: raw.grace_s,
            hosts,
            run_key,
        })
    }

    /// The run's key, loaded; `None` for an insecure run (no TLS, no key).
    pub fn load_key(
        &self,
    ) -> Result<
        Option<std::sync::Arc<crate::formats::runkey::RunKey>>,
        crate::formats::runkey::RunKeyError,
    > {
        self.run_key
            .as_deref()
            .map(|p| crate::formats::runkey::RunKey::load(p).map(std::sync::Arc::new))
            .transpose()
    }

    /// Islands over all hosts.
    pub fn islands(&self) -> u32 {
        self.hosts.iter().map(|h| h.islands).sum()
    }

    /// The host (position) named `name`.
    pub fn host(&self, name: &str) -> Option<u32> {
        self.hosts
            .iter()
            .position(|h| h.name == name)
            .and_then(|p| u32::try_from(p).ok())
    }

    /// Which host runs each island.
    pub fn owners(&self) -> Vec<u32> {
        let mut owners = Vec::new();
        for (k, h) in self.hosts.iter().enumerate() {
            owners.extend(h.island_ids().map(|_| k as u32));
        }
        owners
    }
}

/// Who runs what: the hosts of the run, and which host runs each island.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct HostMap {
    pub run: String,
    pub run_id: u64,
    pub names: Vec<String>,
    /// `owners[i]`: the host of island `i`.
    pub owners: Vec<u32>,
    /// The coordinator's host.
    pub coordinator: u32,
    pub lease_ms: u64,
    pub grace_s: f64,
}

impl HostMap {
    pub fn new(run: &str, run_id: u64, rf: &RunFile) -> HostMap {
        HostMap {
            run: run.to_string(),
            run_id,
            names: rf.hosts.iter().map(|h| h.name.clone()).collect(),
            owners: rf.owners(),
            coordinator: 0,
            lease_ms: rf.lease_ms,
            grace_s: rf.grace_s,
        }
    }

    pub fn hosts(&self) -> u32 {
        u32::try_from(self.names.len()).unwrap_or(u32::MAX)
    }

    pub fn owner(&self, island: u32) -> Option<u32> {
        self.owners.get(island as usize).copied()
    }

    pub fn islands_of(&self, host: u32) -> Vec<u32> {
        (0..self.owners.len() as u32)
            .filter(|&i| self.owners[i as usize] == host)
            .collect()
    }

    pub fn name(&self, host: u32) -> &str {
        self.names.get(host as usize).map_or("?", String::as_str)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const THREE: &str = r#"
lease_ms = 1500
[tls]
ca = "certs/ca.pem"
run_key = "certs/run.key"
[[host]]
name = "a"
endpoint = "quic/10.0.0.1:7447"
islands = 2
workers = 2
cert = "certs/a.pem"
key = "certs/a.key"
[[host]]
name = "b"
endpoint = "quic/10.0.0.2:7447"
islands = 3
workers = 1
cert = "/etc/selfplan/b.pem"
key = "/etc/selfplan/b.key"
[[host]]
name = "c"
endpoint = "quic/10.0.0.3:7447"
islands = 0
workers = 0
cert = "c.pem"
key = "c.key"
"#;

    fn parse(text: &str) -> Result<RunFile, RunFileError> {
        RunFile::parse(text, Path::new("/srv/run/run.toml"))
    }

    #[test]
    fn islands_are_numbered_across_hosts_and_paths_are_relative_to_the_file() {
        let r = parse(THREE).expect("valid");
        assert_eq!(r.islands(), 5);
        assert_eq!(r.owners(), vec![0, 0, 1, 1, 1]);
        assert_eq!(r.hosts[1].island_ids(), 2..5);
        assert_eq!(r.host("c"), Some(2));
        let a = r.hosts[0].tls.as_ref().expect("tls");
        assert_eq!(a.ca, Path::new("/srv/run/certs/ca.pem"));
        let b = r.hosts[1].tls.as_ref().expect("tls");
        assert_eq!(b.cert, Path::new("/etc/selfplan/b.pem"));
        assert_eq!((r.lease_ms, r.grace_s), (1500, 30.0));
    }

    #[test]
    fn mistakes_name_the_key_and_what_is_allowed() {
        let cases = [
            (THREE.replace("lease_ms = 1500", "lease_ms = 5"), "lease_ms"),
            (
                THREE.replace("quic/10.0.0.2:7447", "tcp/10.0.0.2:7447"),
                "host[1].endpoint",
            ),
            (
                THREE.replace("quic/10.0.0.2:7447", "quic/10.0.0.2"),
                "host[1].endpoint",
            ),
            (
                THREE.replace("name = \"b\"", "name = \"a\""),
                "host[1].name",
            ),
            (
                THREE.replace("workers = 1", "workers = 0"),
                "host[1].workers",
            ),
            (THREE.replace("cert = \"c.pem\"\n", ""), "host[2].cert"),
            (
                THREE.replace(
                    "[tls]\nca = \"certs/ca.pem\"\nrun_key = \"certs/run.key\"\n",
                    "",
                ),
                "tls",
            ),
            (
                THREE.replace("run_key = \"certs/run.key\"\n", ""),
                "tls.run_key",
            ),
        ];
        for (text, key) in cases {
            let e = parse(&text).expect_err(key).to_string();
            assert!(
                e.contains(key) && e.contains("/srv/run/run.toml"),
                "{key}: {e}"
            );
        }
        let e = parse(&THREE.replace("lease_ms", "leese_ms")).unwrap_err();
        assert!(e.to_string().contains("leese_ms"), "{e}");
    }

    #[test]
    fn the_shipped_three_host_example_is_valid() {
        let text = include_str!("../../../deploy/example/run.toml");
        let r = RunFile::parse(text, Path::new("/etc/selfplan/run.toml")).expect("valid");
        assert_eq!(r.hosts.len(), 3);
        assert_eq!(r.islands(), 40);
        assert_eq!(r.hosts[2].island_ids(), 24..40);
    }

    #[test]
    fn plain_tcp_needs_insecure_and_no_certificates() {
        let text = r#"
insecure = true
[[host]]
name = "a"
endpoint = "tcp/127.0.0.1:7447"
islands = 1
workers = 1
"#;
        let r = parse(text).expect("valid");
        assert!(r.hosts[0].tls.is_none());
        assert!(parse(&text.replace("insecure = true", "")).is_err());
    }
}
