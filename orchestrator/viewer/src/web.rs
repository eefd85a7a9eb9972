//! Rerun's web viewer served beside the gRPC server (`swarm view --web`): the HTML, JS and
//! wasm viewer bundled in the binary (rerun's `web_viewer` feature), on its own port, opened
//! with the URL of the recording's gRPC proxy.

use super::rerun_sink::{connect_url_on, reach_host};

/// The port the web viewer is served on by default (Rerun's own default).
pub const DEFAULT_WEB_PORT: u16 = re_web_viewer_server::DEFAULT_WEB_VIEWER_SERVER_PORT;

/// A web viewer being served; it stops when dropped.
pub struct WebViewer {
    _server: re_web_viewer_server::WebViewerServer,
    url: String,
}

impl std::fmt::Debug for WebViewer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WebViewer").field("url", &self.url).finish()
    }
}

impl WebViewer {
    /// The URL to open in a browser: the viewer, told to connect to the gRPC proxy.
    pub fn url(&self) -> &str {
        &self.url
    }
}

/// Serves the web viewer on `bind:web_port` (0: a port the system picks), for the recording
/// served over gRPC on `bind:grpc_port`. The browser connects to the gRPC server itself, so
/// both ports must be reachable from it (e.g. both forwarded through SSH).
pub fn serve(
    bind: &str,
    web_port: u16,
    grpc_port: u16,
) -> Result<WebViewer, re_web_viewer_server::WebViewerServerError> {
    let server = rerun::serve_web_viewer(rerun::web_viewer::WebViewerConfig {
        bind_ip: bind.to_owned(),
        web_port: re_web_viewer_server::WebViewerServerPort(web_port),
        open_browser: false,
        ..Default::default()
    })?;
    let base = server.server_url().replace("127.0.0.1", reach_host(bind));
    let url = viewer_url(&base, &connect_url_on(bind, grpc_port));
    Ok(WebViewer {
        _server: server,
        url,
    })
}

/// `BASE/?url=SOURCE`, with the `+` of `rerun+http` escaped (as Rerun's own links do).
pub fn viewer_url(base: &str, source: &str) -> String {
    format!("{base}/?url={}", source.replace('+', "%2B"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_viewer_url_names_the_proxy_with_its_plus_escaped() {
        assert_eq!(
            viewer_url("http://127.0.0.1:9090", &connect_url_on("0.0.0.0", 9876)),
            "http://127.0.0.1:9090/?url=rerun%2Bhttp://127.0.0.1:9876/proxy"
        );
        assert_eq!(
            connect_url_on("10.0.0.2", 9000),
            "rerun+http://10.0.0.2:9000/proxy"
        );
    }

    #[test]
    fn a_served_viewer_answers_with_its_page_on_the_port_it_got() {
        use std::io::{Read, Write};
        let web = serve("127.0.0.1", 0, 9876).expect("serve");
        let base = web.url().split("/?").next().expect("base").to_owned();
        let addr = base.trim_start_matches("http://");
        let mut s = std::net::TcpStream::connect(addr).expect("connect");
        s.write_all(b"GET / HTTP/1.0\r\nHost: x\r\n\r\n")
            .expect("write");
        let mut page = String::new();
        s.read_to_string(&mut page).expect("read");
        assert!(
            page.starts_with("HTTP/1.") && page.contains(" 200 "),
            "{page:.200}"
        );
        assert!(page.contains("re_viewer"), "no viewer in the page");
    }
}
