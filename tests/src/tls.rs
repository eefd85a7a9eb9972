//! A deployment's TLS certificates for the tests between hosts, as PEM files: a certificate
//! authority, and the certificates it signs (a host's names the addresses it is reached at; the
//! launch's is a client certificate). Real keys and certificates (rcgen, ECDSA P-256), read by
//! Zenoh's QUIC links (quinn, rustls) as a user's own would be.

use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};

/// A certificate authority whose certificate is `<dir>/<name>-ca.pem`.
pub struct Authority {
    name: String,
    dir: PathBuf,
    ca: PathBuf,
    issuer: Issuer<'static, KeyPair>,
}

/// A certificate the [`Authority`] signed and its private key.
#[derive(Debug, Clone)]
pub struct Issued {
    /// `<dir>/<name>.pem`.
    pub certificate: PathBuf,
    /// `<dir>/<name>.key`.
    pub private_key: PathBuf,
}

impl Authority {
    /// A new authority (a fresh key), its certificate written to `<dir>/<name>-ca.pem`.
    pub fn new(dir: &Path, name: &str) -> Self {
        let key = KeyPair::generate().expect("CA key");
        let mut params = CertificateParams::new(Vec::<String>::new()).expect("CA parameters");
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        params
            .distinguished_name
            .push(DnType::CommonName, format!("{name} test CA"));
        params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        let cert = params.self_signed(&key).expect("CA certificate");
        let ca = dir.join(format!("{name}-ca.pem"));
        std::fs::write(&ca, cert.pem()).expect("write the CA certificate");
        Self {
            name: name.to_owned(),
            dir: dir.to_owned(),
            ca,
            issuer: Issuer::new(params, key),
        }
    }

    /// The authority's certificate (the file `ca` of a `[tls]` table or `--tls-ca`).
    pub fn ca(&self) -> &Path {
        &self.ca
    }

    /// A certificate for `subject` naming `addresses` (IP addresses or DNS names; a listener's
    /// must name the address a peer connects to), for TLS servers and clients alike, written to
    /// `<dir>/<authority>-<subject>.pem` and `.key`.
    pub fn issue(&self, subject: &str, addresses: &[String]) -> Issued {
        let key = KeyPair::generate().expect("key");
        let mut params = CertificateParams::new(addresses.to_vec()).expect("addresses");
        params.distinguished_name.push(DnType::CommonName, subject);
        params.use_authority_key_identifier_extension = true;
        params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        params.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        let cert = params.signed_by(&key, &self.issuer).expect("sign");
        let stem = format!("{}-{subject}", self.name);
        let certificate = self.dir.join(format!("{stem}.pem"));
        let private_key = self.dir.join(format!("{stem}.key"));
        std::fs::write(&certificate, cert.pem()).expect("write the certificate");
        std::fs::write(&private_key, key.serialize_pem()).expect("write the key");
        Issued {
            certificate,
            private_key,
        }
    }
}

/// Appends the `[tls]` table for the launch's files to the hosts file `file`.
pub fn append_hosts_table(file: &Path, ca: &Path, launch: &Issued) {
    let text = std::fs::read_to_string(file).expect("hosts file");
    std::fs::write(file, format!("{text}{}", hosts_table(ca, launch))).expect("hosts file");
}

/// The `[tls]` table of a hosts file for the launch's files.
pub fn hosts_table(ca: &Path, launch: &Issued) -> String {
    format!(
        "[tls]\nca = \"{}\"\ncertificate = \"{}\"\nprivate_key = \"{}\"\n",
        ca.display(),
        launch.certificate.display(),
        launch.private_key.display()
    )
}

/// The `swarm host` arguments for encrypted links with `ca` and `host`'s files.
pub fn host_args(ca: &Path, host: &Issued) -> Vec<String> {
    vec![
        "--tls-ca".into(),
        ca.display().to_string(),
        "--tls-cert".into(),
        host.certificate.display().to_string(),
        "--tls-key".into(),
        host.private_key.display().to_string(),
    ]
}
