//! `latentpick-server healthcheck` (and `latentpick healthcheck`): asks a running server's `/healthz` (or any
//! path) over plain HTTP/1.1 and exits 0 only on `200 OK`. The container
//! image's `HEALTHCHECK` runs it, so the image needs no curl.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::Duration;

use anyhow::Context;
use clap::Args;

/// `healthcheck` flags.
#[derive(Debug, Clone, Args)]
pub struct HealthcheckArgs {
    /// Server address; an unspecified host (0.0.0.0, [::]) means this machine.
    #[arg(long, env = "LATENTPICK_HTTP_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// Path to ask.
    #[arg(long, default_value = "/healthz")]
    pub path: String,
    /// Give up after this many milliseconds.
    #[arg(long, default_value_t = 2000)]
    pub timeout_ms: u64,
}

/// Where to connect for `addr`: its first resolved address, with an
/// unspecified (listen-on-all) host replaced by loopback.
pub fn target(addr: &str) -> anyhow::Result<SocketAddr> {
    let mut resolved =
        addr.to_socket_addrs().with_context(|| format!("server address {addr:?}: expected host:port"))?;
    let mut target =
        resolved.next().with_context(|| format!("server address {addr:?} resolves to nothing"))?;
    if target.ip().is_unspecified() {
        target.set_ip(if target.is_ipv4() {
            std::net::Ipv4Addr::LOCALHOST.into()
        } else {
            std::net::Ipv6Addr::LOCALHOST.into()
        });
    }
    Ok(target)
}

/// GETs `path` from `addr`; `Ok` with the status line on 200, an error
/// naming the status (or the connection failure) otherwise.
pub fn check(addr: SocketAddr, path: &str, timeout: Duration) -> anyhow::Result<String> {
    let mut stream =
        TcpStream::connect_timeout(&addr, timeout).with_context(|| format!("cannot connect to {addr}"))?;
    stream.set_read_timeout(Some(timeout))?;
    stream.set_write_timeout(Some(timeout))?;
    let request = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    stream.write_all(request.as_bytes())?;
    // The status line is all we need; a health answer is a few bytes.
    let mut head = Vec::with_capacity(256);
    stream.take(4096).read_to_end(&mut head).with_context(|| format!("no answer from {addr}"))?;
    let text = String::from_utf8_lossy(&head);
    let status_line = text.lines().next().unwrap_or_default().trim().to_string();
    let code = status_line.split_whitespace().nth(1).unwrap_or_default();
    if code == "200" {
        Ok(status_line)
    } else if status_line.is_empty() {
        anyhow::bail!("{addr}{path}: empty answer")
    } else {
        anyhow::bail!("{addr}{path}: {status_line}")
    }
}

/// Runs the check and prints the status line.
pub fn run(args: &HealthcheckArgs) -> anyhow::Result<()> {
    let addr = target(&args.addr)?;
    let status = check(addr, &args.path, Duration::from_millis(args.timeout_ms.max(1)))?;
    println!("{addr}{}: {status}", args.path);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    /// A one-shot server that answers the first request with `reply`.
    fn answer_once(reply: &'static str) -> SocketAddr {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let addr = listener.local_addr().expect("addr");
        std::thread::spawn(move || {
            let (mut s, _) = listener.accept().expect("accept");
            // Read the whole request first: closing with unread bytes resets the connection.
            let mut request = Vec::new();
            let mut buf = [0u8; 1024];
            while !request.ends_with(b"\r\n\r\n") {
                match s.read(&mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(n) => request.extend_from_slice(&buf[..n]),
                }
            }
            let _ = s.write_all(reply.as_bytes());
        });
        addr
    }

    #[test]
    fn ok_on_200_and_error_on_503() {
        let ok = answer_once("HTTP/1.1 200 OK\r\ncontent-length: 2\r\n\r\nok");
        assert_eq!(check(ok, "/healthz", Duration::from_secs(2)).expect("ok"), "HTTP/1.1 200 OK");
        let busy = answer_once("HTTP/1.1 503 Service Unavailable\r\n\r\n");
        let e = check(busy, "/readyz", Duration::from_secs(2)).expect_err("an error").to_string();
        assert!(e.contains("503"), "{e}");
    }

    #[test]
    fn refused_connection_is_an_error() {
        let addr = TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr"); // dropped: nothing listens
        let e = check(addr, "/healthz", Duration::from_millis(500)).expect_err("an error").to_string();
        assert!(e.contains("cannot connect"), "{e}");
    }

    #[test]
    fn listen_on_all_means_loopback() {
        assert_eq!(target("0.0.0.0:8080").expect("ok"), "127.0.0.1:8080".parse().expect("ok"));
        assert_eq!(target("[::]:8080").expect("ok"), "[::1]:8080".parse().expect("ok"));
        assert!(target("no-port").is_err());
    }
}
