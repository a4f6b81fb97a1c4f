//! `--connect` URLs: ours (`udpin:HOST:PORT`), and the spellings users bring from MAVSDK
//! (`udp://:14540`, `udpin://0.0.0.0:14540`, `tcp://HOST:PORT`, `serial:///dev/ttyUSB0:57600`)
//! and MAVProxy (`udp:HOST:PORT`, `tcp:HOST:PORT`, `/dev/ttyUSB0,57600`), each turned into the
//! one form the link opens. Anything else is refused with the accepted forms listed. Pure.

/// A `--connect` URL that cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("--connect `{url}`: {msg}")]
pub struct ConnectError {
    pub url: String,
    pub msg: String,
}

const FORMS: &str = "accepted: udpin:HOST:PORT (listen), udpout:HOST:PORT, tcpin:HOST:PORT, tcpout:HOST:PORT, serial:PATH:BAUD; \
also MAVSDK udp://[HOST]:PORT, udpin://, udpout://, tcp://HOST:PORT, tcpin://, serial://PATH[:BAUD], \
and MAVProxy udp:HOST:PORT, tcp:HOST:PORT, PATH,BAUD";

/// MAVSDK's serial default when a URL gives no baud rate.
const MAVSDK_DEFAULT_BAUD: u32 = 57600;

/// The canonical form of `url` (`KIND:ADDRESS`), or why it cannot be used.
pub fn normalize(url: &str) -> Result<String, ConnectError> {
    let err = |m: String| ConnectError {
        url: url.to_string(),
        msg: m,
    };
    let u = url.trim();
    let (kind, rest, mavsdk) = if let Some((k, r)) = u.split_once("://") {
        (k, r, true)
    } else if u.starts_with('/') || u.to_ascii_uppercase().starts_with("COM") {
        // A bare device path (MAVProxy's `--master=/dev/ttyUSB0,57600`).
        ("serial", u, false)
    } else {
        match u.split_once(':') {
            Some((k, r)) => (k, r, false),
            None => return Err(err(format!("expected KIND:ADDRESS; {FORMS}"))),
        }
    };
    let kind = match (kind, mavsdk) {
        ("udpin" | "udpout" | "tcpin" | "tcpout" | "serial", _) => kind,
        // MAVSDK's udp:// and MAVProxy's udp: listen; their tcp:// and tcp: connect.
        ("udp", _) => "udpin",
        ("tcp", _) => "tcpout",
        _ => return Err(err(format!("unknown kind `{kind}`; {FORMS}"))),
    };
    if kind == "serial" {
        let (path, baud) = match rest.rsplit_once([':', ',']) {
            Some((p, b)) if b.chars().all(|c| c.is_ascii_digit()) && !b.is_empty() => (p, b.parse::<u32>().ok()),
            _ if mavsdk => (rest, Some(MAVSDK_DEFAULT_BAUD)),
            _ => {
                return Err(err(format!(
                    "expected serial:PATH:BAUD with a whole-number baud rate; {FORMS}"
                )));
            }
        };
        return match baud {
            Some(b) if b > 0 && !path.is_empty() => Ok(format!("serial:{path}:{b}")),
            _ => Err(err(format!(
                "expected serial:PATH:BAUD with a whole-number baud rate; {FORMS}"
            ))),
        };
    }
    let (host, port) = rest
        .rsplit_once(':')
        .ok_or_else(|| err(format!("expected HOST:PORT; {FORMS}")))?;
    let host = match host {
        // MAVSDK's `udp://:14540` listens on every interface.
        "" if kind == "udpin" || kind == "tcpin" => "0.0.0.0",
        "" => return Err(err(format!("{kind} needs a HOST to send to; {FORMS}"))),
        h => h,
    };
    if port.parse::<u16>().is_err() {
        return Err(err(format!("expected HOST:PORT with a port 0..65535; {FORMS}")));
    }
    Ok(format!("{kind}:{host}:{port}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spellings_of_mavsdk_and_mavproxy_are_accepted() {
        for (given, canonical) in [
            ("udpin:0.0.0.0:14540", "udpin:0.0.0.0:14540"),
            ("udpout:127.0.0.1:14550", "udpout:127.0.0.1:14550"),
            ("tcpout:127.0.0.1:5760", "tcpout:127.0.0.1:5760"),
            ("serial:/dev/ttyACM0:921600", "serial:/dev/ttyACM0:921600"),
            ("udp://:14540", "udpin:0.0.0.0:14540"),
            ("udp://127.0.0.1:14540", "udpin:127.0.0.1:14540"),
            ("udpin://0.0.0.0:14540", "udpin:0.0.0.0:14540"),
            ("udpout://10.0.0.2:14550", "udpout:10.0.0.2:14550"),
            ("tcp://127.0.0.1:5760", "tcpout:127.0.0.1:5760"),
            ("tcpin://:5760", "tcpin:0.0.0.0:5760"),
            ("serial:///dev/ttyUSB0:57600", "serial:/dev/ttyUSB0:57600"),
            ("serial:///dev/ttyUSB0", "serial:/dev/ttyUSB0:57600"),
            ("udp:127.0.0.1:14550", "udpin:127.0.0.1:14550"),
            ("tcp:127.0.0.1:5760", "tcpout:127.0.0.1:5760"),
            ("/dev/ttyUSB0,57600", "serial:/dev/ttyUSB0:57600"),
            ("/dev/ttyUSB0:115200", "serial:/dev/ttyUSB0:115200"),
        ] {
            assert_eq!(normalize(given).unwrap(), canonical, "{given}");
        }
    }

    #[test]
    fn what_cannot_be_used_is_refused_with_the_forms() {
        for bad in [
            "udpin:14540",
            "radio:1:2",
            "serial:/dev/ttyACM0",
            "/dev/ttyUSB0",
            "udpout:127.0.0.1:99999",
            "udpout://:14550",
            "http://x:1",
        ] {
            let e = normalize(bad).unwrap_err().to_string();
            assert!(e.starts_with("--connect") && e.contains("accepted:"), "{bad}: {e}");
        }
    }
}
