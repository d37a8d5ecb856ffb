//! Source URIs as docs/architecture.md (Conventions) names them: `synthetic[:k=v,...]`, `video:PATH`,
//! `capture:N`, `igtl://HOST[:PORT]`. Parsing only; opening a source is
//! `frames::open`'s job.

use std::fmt;
use std::path::PathBuf;

use super::synthetic::SyntheticParams;

/// The OpenIGTLink port PlusServer listens on by default.
pub const IGTL_DEFAULT_PORT: u16 = 18944;

#[derive(Debug, Clone, PartialEq)]
pub enum SourceUri {
    Synthetic(SyntheticParams),
    Video(PathBuf),
    Capture(i32),
    Igtl { host: String, port: u16 },
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("source {uri:?}: {why}")]
pub struct UriError {
    pub uri: String,
    pub why: String,
}

impl SourceUri {
    /// A live source (a scanner, a frame grabber): read on its own thread,
    /// opened again with backoff when it drops. A file or the phantom is
    /// not live (it is paced, [`super::Paced`], where it stands in for one).
    pub fn is_live(&self) -> bool {
        match self {
            SourceUri::Igtl { .. } | SourceUri::Capture(_) => true,
            SourceUri::Synthetic(_) | SourceUri::Video(_) => false,
        }
    }

    pub fn parse(s: &str) -> Result<Self, UriError> {
        let err = |why: String| UriError {
            uri: s.to_string(),
            why,
        };
        if let Some(rest) = s.strip_prefix("igtl://") {
            let port_of = |p: &str| {
                p.parse::<u16>()
                    .map_err(|_| err(format!("port {p:?} is not a number from 0 to 65535")))
            };
            // An IPv6 address in brackets, as in URLs: igtl://[::1]:18944.
            if let Some(inner) = rest.strip_prefix('[') {
                let Some((host, after)) = inner.split_once(']') else {
                    return Err(err("no closing ']' after the IPv6 address".into()));
                };
                let port = match after {
                    "" => IGTL_DEFAULT_PORT,
                    a => match a.strip_prefix(':') {
                        Some(p) => port_of(p)?,
                        None => return Err(err(format!("{a:?} after ']': expected :PORT"))),
                    },
                };
                if host.is_empty() {
                    return Err(err("no host given (igtl://HOST[:PORT])".into()));
                }
                return Ok(SourceUri::Igtl {
                    host: host.to_string(),
                    port,
                });
            }
            let (host, port) = match rest.rsplit_once(':') {
                Some((h, p)) => (
                    h,
                    p.parse::<u16>()
                        .map_err(|_| err(format!("port {p:?} is not a number from 0 to 65535")))?,
                ),
                None => (rest, IGTL_DEFAULT_PORT),
            };
            if host.is_empty() {
                return Err(err("no host given (igtl://HOST[:PORT])".into()));
            }
            return Ok(SourceUri::Igtl {
                host: host.to_string(),
                port,
            });
        }
        let (scheme, rest) = match s.split_once(':') {
            Some((a, b)) => (a, Some(b)),
            None => (s, None),
        };
        match scheme {
            "synthetic" => SyntheticParams::parse(rest.unwrap_or(""))
                .map(SourceUri::Synthetic)
                .map_err(err),
            "video" => match rest {
                Some(p) if !p.is_empty() => Ok(SourceUri::Video(PathBuf::from(p))),
                _ => Err(err("no path given (video:PATH)".into())),
            },
            "capture" => rest
                .and_then(|n| n.parse::<i32>().ok())
                .filter(|n| *n >= 0)
                .map(SourceUri::Capture)
                .ok_or_else(|| err("expected a device number (capture:N, N >= 0)".into())),
            _ => Err(err(
                "unknown kind of source; expected synthetic[:k=v,...], video:PATH, capture:N or \
                 igtl://HOST[:PORT]"
                    .into(),
            )),
        }
    }
}

impl fmt::Display for SourceUri {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SourceUri::Synthetic(p) => write!(f, "synthetic:{}", p.to_query()),
            SourceUri::Video(p) => write!(f, "video:{}", p.display()),
            SourceUri::Capture(n) => write!(f, "capture:{n}"),
            SourceUri::Igtl { host, port } if host.contains(':') => {
                write!(f, "igtl://[{host}]:{port}")
            }
            SourceUri::Igtl { host, port } => write!(f, "igtl://{host}:{port}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_kind() {
        assert_eq!(
            SourceUri::parse("video:clip.mp4").unwrap(),
            SourceUri::Video("clip.mp4".into())
        );
        assert_eq!(
            SourceUri::parse("capture:2").unwrap(),
            SourceUri::Capture(2)
        );
        assert_eq!(
            SourceUri::parse("igtl://scanner").unwrap(),
            SourceUri::Igtl {
                host: "scanner".into(),
                port: 18944
            }
        );
        assert_eq!(
            SourceUri::parse("igtl://127.0.0.1:5000").unwrap(),
            SourceUri::Igtl {
                host: "127.0.0.1".into(),
                port: 5000
            }
        );
        let SourceUri::Synthetic(p) = SourceUri::parse("synthetic:seed=9,noise=0").unwrap() else {
            panic!()
        };
        assert_eq!((p.seed, p.noise), (9, 0.0));
        assert!(matches!(
            SourceUri::parse("synthetic").unwrap(),
            SourceUri::Synthetic(_)
        ));
    }

    #[test]
    fn an_ipv6_host_in_brackets_is_taken_and_connected_to() {
        assert_eq!(
            SourceUri::parse("igtl://[::1]:5000").unwrap(),
            SourceUri::Igtl {
                host: "::1".into(),
                port: 5000
            }
        );
        assert_eq!(
            SourceUri::parse("igtl://[fe80::1]").unwrap(),
            SourceUri::Igtl {
                host: "fe80::1".into(),
                port: IGTL_DEFAULT_PORT
            }
        );
        for (s, want) in [
            ("igtl://[::1", "closing ']'"),
            ("igtl://[::1]x", "expected :PORT"),
            ("igtl://[]:5", "no host"),
        ] {
            let e = SourceUri::parse(s).unwrap_err().to_string();
            assert!(e.contains(want), "{s}: {e}");
        }
        // A real connection to the IPv6 loopback, where the machine has one.
        let Ok(l) = std::net::TcpListener::bind("[::1]:0") else {
            eprintln!(
                "SKIPPED an_ipv6_host_in_brackets_is_taken_and_connected_to: no IPv6 loopback"
            );
            return;
        };
        let port = l.local_addr().unwrap().port();
        let uri = SourceUri::parse(&format!("igtl://[::1]:{port}")).unwrap();
        assert_eq!(uri.to_string(), format!("igtl://[::1]:{port}"));
        let src = crate::frames::open(&uri).unwrap_or_else(|e| panic!("{e}"));
        assert!(l.accept().is_ok());
        drop(src);
    }

    #[test]
    fn display_round_trips() {
        for s in [
            "video:a/b.mp4",
            "capture:0",
            "igtl://h:18944",
            "igtl://[::1]:18944",
        ] {
            assert_eq!(SourceUri::parse(s).unwrap().to_string(), s);
        }
        let u = SourceUri::parse("synthetic:seed=3,amp=5,dof=2").unwrap();
        assert_eq!(SourceUri::parse(&u.to_string()).unwrap(), u);
        let c = SourceUri::parse("synthetic:dof=2,coupling=0.5").unwrap();
        assert!(c.to_string().ends_with(",dof=2,coupling=0.5"), "{c}");
        assert_eq!(SourceUri::parse(&c.to_string()).unwrap(), c);
    }

    #[test]
    fn bad_uris_say_what_is_wrong() {
        for (s, want) in [
            ("webcam", "unknown kind of source"),
            ("video:", "no path"),
            ("capture:x", "device number"),
            ("capture:-1", "device number"),
            ("igtl://h:99999", "port"),
            ("igtl://", "no host"),
            ("synthetic:seed=x", "seed"),
            ("synthetic:colour=red", "colour"),
        ] {
            let e = SourceUri::parse(s).unwrap_err().to_string();
            assert!(e.contains(want), "{s}: {e}");
        }
    }
}
