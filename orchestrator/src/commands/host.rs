//! `swarm host`: serve launches on this machine (see [`crate::host`]).

use super::CommandResult;
use anyhow::Context;
use broker_free_ipc::zenoh::TlsFiles;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use swarm_runtime::host::{HostOptions, serve};

/// Arguments of `swarm host`.
#[derive(Debug, clap::Args)]
pub struct HostArgs {
    /// The Zenoh endpoint to listen on, e.g. `tcp/10.0.0.2:7447`, or `quic/10.0.0.2:7447`
    /// (UDP, encrypted) with the three `--tls-*` files.
    #[arg(long, value_name = "tcp/ADDR:PORT")]
    pub listen: String,
    /// The name the hosts file gives this host [default: the machine's host name].
    #[arg(long)]
    pub name: Option<String>,
    /// The deployment's credential: a file of `user:password` lines (the first is this host's
    /// own); launches without one of them are refused.
    #[arg(long, value_name = "FILE")]
    pub credentials: Option<PathBuf>,
    /// The `agent` binary [default: next to `swarm`].
    #[arg(long)]
    pub agent_bin: Option<PathBuf>,
    /// Where each run's folder (agent configuration, logs) is made [default: ./host-runs].
    #[arg(long)]
    pub folder: Option<PathBuf>,
    /// The link lease this host announces, in ms (200 to 3,600,000): a launch that hears
    /// nothing from it for this long counts it lost. Use the hosts file's `[zenoh] lease_ms`
    /// [default: Zenoh's, 10000].
    #[arg(long, value_name = "MS")]
    pub lease_ms: Option<u64>,
    /// TLS: the deployment's certificate authority (PEM). With `--tls-cert` and `--tls-key`,
    /// every link is encrypted and a launch must show a certificate this authority signed.
    #[arg(long, value_name = "FILE")]
    pub tls_ca: Option<PathBuf>,
    /// TLS: this host's certificate (PEM), signed by `--tls-ca`, naming the address (or DNS
    /// name) of `--listen`.
    #[arg(long, value_name = "FILE")]
    pub tls_cert: Option<PathBuf>,
    /// TLS: the private key of `--tls-cert` (PEM).
    #[arg(long, value_name = "FILE")]
    pub tls_key: Option<PathBuf>,
}

/// The three `--tls-*` files: all or none.
fn tls_files(args: &HostArgs) -> anyhow::Result<Option<TlsFiles>> {
    match (&args.tls_ca, &args.tls_cert, &args.tls_key) {
        (None, None, None) => Ok(None),
        (Some(ca), Some(certificate), Some(private_key)) => Ok(Some(TlsFiles {
            ca: ca.clone(),
            certificate: certificate.clone(),
            private_key: private_key.clone(),
        })),
        _ => {
            let missing: Vec<&str> = [
                ("--tls-ca", args.tls_ca.is_none()),
                ("--tls-cert", args.tls_cert.is_none()),
                ("--tls-key", args.tls_key.is_none()),
            ]
            .into_iter()
            .filter_map(|(flag, absent)| absent.then_some(flag))
            .collect();
            anyhow::bail!(
                "TLS needs --tls-ca, --tls-cert and --tls-key together; missing {}",
                missing.join(", ")
            )
        }
    }
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Runs `swarm host` until Ctrl-C (or SIGTERM).
pub fn run(args: &HostArgs) -> CommandResult {
    let name = match &args.name {
        Some(n) => n.clone(),
        None => std::fs::read_to_string("/proc/sys/kernel/hostname")
            .context("cannot read the host name; pass --name")?
            .trim()
            .to_owned(),
    };
    anyhow::ensure!(
        !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_'),
        "--name {name:?}: expected letters, digits, `-` and `_`"
    );
    // Room for the ports and bridges of the most agents a host runs (swarm_runtime::limits).
    let want = swarm_runtime::limits::open_files_needed_by_host(
        swarm_protocol::topics::MAX_AGENTS_PER_HOST as u64,
    );
    match swarm_runtime::limits::raise_open_files(want) {
        Ok(limit) if limit < want => eprintln!(
            "swarm host: warning: the open-file limit (RLIMIT_NOFILE) is {limit}, below the \
             {want} that {} agents need; a large launch may fail (raise it with `ulimit -n`)",
            swarm_protocol::topics::MAX_AGENTS_PER_HOST
        ),
        Ok(_) => {}
        Err(e) => eprintln!("swarm host: warning: cannot read the open-file limit: {e}"),
    }
    let tls = tls_files(args)?;
    let agent_bin = match &args.agent_bin {
        Some(p) => p.clone(),
        None => std::env::current_exe()
            .context("cannot locate the swarm binary")?
            .with_file_name("agent"),
    };
    anyhow::ensure!(
        agent_bin.exists(),
        "the agent binary {} does not exist (build it: cargo build --bins, or pass --agent-bin)",
        agent_bin.display()
    );
    if let Err(e) = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst)) {
        tracing::warn!(error = %e, "cannot install the Ctrl-C handler");
    }
    let opts = HostOptions {
        listen: args.listen.clone(),
        name,
        credentials: args.credentials.clone(),
        agent_bin,
        lease_ms: args.lease_ms,
        tls,
        folder: args
            .folder
            .clone()
            .unwrap_or_else(|| PathBuf::from("host-runs")),
    };
    serve(&opts, &INTERRUPTED).with_context(|| format!("swarm host --listen {}", opts.listen))?;
    Ok(ExitCode::SUCCESS)
}
