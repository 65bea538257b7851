//! Finding LAN instruments: a VXI-11 portmapper query (`GETPORT` of the core channel, program
//! 0x0607AF, over UDP port 111, as NI-VISA's and pyvisa-py's `list_resources` do) sent to every
//! address of a subnet (and to its broadcast address), then each instrument that answers asked
//! `*IDN?` over VXI-11. Each one found is reported with its resource names.

use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use crate::link::Link;
use crate::vxi11::{Vxi11Link, Xdr, XdrReader, DEVICE_CORE, PORTMAPPER_PROGRAM};

/// A LAN instrument that answered.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Found {
    /// Its address.
    pub host: Ipv4Addr,
    /// Its VXI-11 resource name, `TCPIP::HOST::inst0::INSTR`.
    pub resource: String,
    /// Its raw-socket resource name when port 5025 accepts a connection.
    pub socket_resource: Option<String>,
    /// Its `*IDN?` answer, when it gave one.
    pub identity: Option<String>,
}

/// The addresses of `cidr` (`10.0.10.0/24`; a plain address is itself): every host address and
/// the broadcast address. At most 4096.
pub fn addresses(cidr: &str) -> Result<Vec<Ipv4Addr>, String> {
    let (address, prefix) = match cidr.split_once('/') {
        Some((a, p)) => (
            a,
            p.parse::<u32>()
                .map_err(|_| format!("\"{cidr}\": the prefix is not a number"))?,
        ),
        None => (cidr, 32),
    };
    let address: Ipv4Addr = address
        .trim()
        .parse()
        .map_err(|_| format!("\"{cidr}\" is not an IPv4 address or subnet (10.0.10.0/24)"))?;
    if !(20..=32).contains(&prefix) {
        return Err(format!(
            "\"{cidr}\": a subnet from /20 (4096 addresses) to /32"
        ));
    }
    let mask = u32::MAX.checked_shl(32 - prefix).unwrap_or(0);
    let network = u32::from(address) & mask;
    let size = 1u32 << (32 - prefix);
    Ok(match prefix {
        32 => vec![address],
        31 => vec![Ipv4Addr::from(network), Ipv4Addr::from(network + 1)],
        _ => (1..size).map(|i| Ipv4Addr::from(network + i)).collect(),
    })
}

/// The portmapper's `GETPORT` call for the VXI-11 core channel over UDP.
fn getport_call(xid: u32) -> Vec<u8> {
    Xdr::default()
        .u32(xid)
        .u32(0) // CALL
        .u32(2)
        .u32(PORTMAPPER_PROGRAM)
        .u32(2)
        .u32(3) // GETPORT
        .u32(0)
        .u32(0)
        .u32(0)
        .u32(0)
        .u32(DEVICE_CORE)
        .u32(1)
        .u32(6) // TCP
        .u32(0)
        .0
}

/// The port in a `GETPORT` reply to `xid`, if it is one and not 0.
fn getport_reply(bytes: &[u8], xid: u32) -> Option<u32> {
    let mut r = XdrReader::new(bytes);
    if r.u32().ok()? != xid || r.u32().ok()? != 1 || r.u32().ok()? != 0 {
        return None;
    }
    let _flavor = r.u32().ok()?;
    let _verifier = r.opaque().ok()?;
    if r.u32().ok()? != 0 {
        return None;
    }
    r.u32().ok().filter(|port| *port != 0)
}

/// Asks every address in `targets` for a VXI-11 core channel (UDP, port `portmapper_port`),
/// waits `timeout` for the answers, then asks each instrument that answered for `*IDN?`.
pub fn discover(
    targets: &[Ipv4Addr],
    portmapper_port: u16,
    timeout: Duration,
) -> std::io::Result<Vec<Found>> {
    let socket = UdpSocket::bind(("0.0.0.0", 0))?;
    socket.set_broadcast(true)?;
    let xid = std::process::id() ^ 0x5EED_0000;
    let call = getport_call(xid);
    for target in targets {
        // An unreachable address is not an error of the search.
        let _ = socket.send_to(&call, SocketAddr::from((*target, portmapper_port)));
    }
    let deadline = Instant::now() + timeout;
    let mut hosts: Vec<Ipv4Addr> = Vec::new();
    let mut buf = [0u8; 512];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        socket.set_read_timeout(Some(left))?;
        match socket.recv_from(&mut buf) {
            Ok((n, SocketAddr::V4(from))) => {
                if getport_reply(&buf[..n], xid).is_some() && !hosts.contains(from.ip()) {
                    hosts.push(*from.ip());
                }
            }
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                break
            }
            Err(_) => {}
        }
    }
    hosts.sort();
    Ok(hosts
        .into_iter()
        .map(|host| {
            let name = host.to_string();
            let identity = Vxi11Link::open_via(
                &name,
                portmapper_port,
                "inst0",
                timeout.max(Duration::from_millis(500)),
            )
            .ok()
            .and_then(|mut link| {
                link.write_all(b"*IDN?\n", Duration::from_secs(1)).ok()?;
                let mut reply = [0u8; 256];
                let n = link.read(&mut reply, Duration::from_secs(1)).ok()?;
                Some(String::from_utf8_lossy(&reply[..n]).trim().to_owned())
            });
            let socket_resource = std::net::TcpStream::connect_timeout(
                &SocketAddr::from((host, crate::resource::SCPI_RAW_PORT)),
                Duration::from_millis(300),
            )
            .ok()
            .map(|_| format!("TCPIP::{host}::{}::SOCKET", crate::resource::SCPI_RAW_PORT));
            Found {
                host,
                resource: format!("TCPIP::{host}::inst0::INSTR"),
                socket_resource,
                identity,
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subnets_expand_to_their_addresses() {
        let all = addresses("10.0.10.0/29").unwrap();
        assert_eq!(all.first(), Some(&Ipv4Addr::new(10, 0, 10, 1)));
        assert_eq!(
            all.last(),
            Some(&Ipv4Addr::new(10, 0, 10, 7)),
            "the broadcast address too"
        );
        assert_eq!(all.len(), 7);
        assert_eq!(
            addresses("127.0.0.5").unwrap(),
            [Ipv4Addr::new(127, 0, 0, 5)]
        );
        assert!(addresses("10.0.0.0/8").is_err());
        assert!(addresses("nope/24").is_err());
    }

    #[test]
    fn getport_round_trip() {
        let call = getport_call(7);
        assert_eq!(call.len(), 14 * 4);
        let reply = Xdr::default()
            .u32(7)
            .u32(1)
            .u32(0)
            .u32(0)
            .u32(0)
            .u32(0)
            .u32(1024)
            .0;
        assert_eq!(getport_reply(&reply, 7), Some(1024));
        assert_eq!(getport_reply(&reply, 8), None);
    }
}
