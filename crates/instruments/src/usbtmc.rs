//! USBTMC (USB Test and Measurement Class 1.0, with its USB488 subclass): the bulk-OUT and
//! bulk-IN messages with their 12-byte headers (pure functions, tested against the spec's
//! layout), and a [`Link`] over them with `nusb` (pure Rust, no libusb).
//!
//! - `DEV_DEP_MSG_OUT` (MsgID 1): bTag, its inverse, a reserved byte, TransferSize (u32, little
//!   endian), bmTransferAttributes (bit 0 EOM), three reserved bytes, the data, padding to a
//!   multiple of four.
//! - `REQUEST_DEV_DEP_MSG_IN` (MsgID 2): the same header with the most bytes the host takes
//!   and no data; the device answers on bulk-IN with a `DEV_DEP_MSG_IN` header (MsgID 2, the
//!   same bTag, TransferSize, EOM) and the data.
//!
//! The device is found by vendor id, product id and serial number; its USBTMC interface is the
//! one of class 0xFE, subclass 0x03, with one bulk-OUT and one bulk-IN endpoint. On Linux the
//! kernel's `usbtmc` driver is detached from the interface, and the user needs access to the
//! device node (a udev rule such as `SUBSYSTEM=="usb", ATTR{idVendor}=="2a8d", MODE="0660",
//! GROUP="plugdev"`). Tested here on the message layout only: this machine has no USB device.

use std::collections::VecDeque;
use std::io;
use std::time::Duration;

use nusb::descriptors::TransferType;
use nusb::transfer::{Buffer, Bulk, In, Out};
use nusb::MaybeFuture;

use crate::link::Link;

/// `DEV_DEP_MSG_OUT`.
pub const DEV_DEP_MSG_OUT: u8 = 1;
/// `REQUEST_DEV_DEP_MSG_IN` (and the device's `DEV_DEP_MSG_IN`).
pub const DEV_DEP_MSG_IN: u8 = 2;
/// The USBTMC interface class and subclass.
pub const USBTMC_CLASS: (u8, u8) = (0xFE, 0x03);

fn header(msg_id: u8, tag: u8, transfer_size: u32, attributes: u8, term_char: u8) -> [u8; 12] {
    let size = transfer_size.to_le_bytes();
    [
        msg_id, tag, !tag, 0, size[0], size[1], size[2], size[3], attributes, term_char, 0, 0,
    ]
}

/// A `DEV_DEP_MSG_OUT` with `data`, the end of the message when `eom`.
pub fn dev_dep_msg_out(tag: u8, data: &[u8], eom: bool) -> Vec<u8> {
    let mut out = header(DEV_DEP_MSG_OUT, tag, data.len() as u32, u8::from(eom), 0).to_vec();
    out.extend_from_slice(data);
    out.resize(out.len().div_ceil(4) * 4, 0);
    out
}

/// A `REQUEST_DEV_DEP_MSG_IN` for at most `max_bytes`.
pub fn request_dev_dep_msg_in(tag: u8, max_bytes: u32) -> Vec<u8> {
    header(DEV_DEP_MSG_IN, tag, max_bytes, 0, 0).to_vec()
}

/// The data of a device's `DEV_DEP_MSG_IN` answering `tag`, and whether it ends the message.
pub fn parse_dev_dep_msg_in(bytes: &[u8], tag: u8) -> Result<(Vec<u8>, bool), String> {
    if bytes.len() < 12 {
        return Err(format!("a USBTMC header is 12 bytes, got {}", bytes.len()));
    }
    if bytes[0] != DEV_DEP_MSG_IN {
        return Err(format!(
            "MsgID {} where DEV_DEP_MSG_IN (2) was expected",
            bytes[0]
        ));
    }
    if bytes[1] != tag || bytes[2] != !tag {
        return Err(format!(
            "bTag {} (inverse {}) answers a request tagged {tag}",
            bytes[1], bytes[2]
        ));
    }
    let size = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]) as usize;
    if bytes.len() < 12 + size {
        return Err(format!(
            "TransferSize {size} but only {} data bytes",
            bytes.len() - 12
        ));
    }
    Ok((bytes[12..12 + size].to_vec(), bytes[8] & 1 == 1))
}

/// The next bTag after `tag` (1..=255, never 0).
pub fn next_tag(tag: u8) -> u8 {
    if tag == 255 {
        1
    } else {
        tag + 1
    }
}

/// A USBTMC device's link.
pub struct UsbtmcLink {
    out: nusb::Endpoint<Bulk, Out>,
    input: nusb::Endpoint<Bulk, In>,
    max_packet: usize,
    tag: u8,
    inbox: VecDeque<u8>,
    _interface: nusb::Interface,
}

fn other(message: String) -> io::Error {
    io::Error::other(message)
}

impl UsbtmcLink {
    /// Opens the USBTMC interface of the device `vendor_id:product_id` with `serial`.
    pub fn open(vendor_id: u16, product_id: u16, serial: &str) -> io::Result<UsbtmcLink> {
        let devices: Vec<nusb::DeviceInfo> = nusb::list_devices()
            .wait()
            .map_err(io::Error::from)?
            .collect();
        let info = devices
            .iter()
            .find(|d| {
                d.vendor_id() == vendor_id
                    && d.product_id() == product_id
                    && d.serial_number().is_some_and(|s| s.eq_ignore_ascii_case(serial))
            })
            .ok_or_else(|| {
                let seen: Vec<String> = devices
                    .iter()
                    .map(|d| {
                        format!(
                            "0x{:04X}:0x{:04X} {}",
                            d.vendor_id(),
                            d.product_id(),
                            d.serial_number().unwrap_or("(no serial)")
                        )
                    })
                    .collect();
                io::Error::new(
                    io::ErrorKind::NotFound,
                    format!(
                        "no USB device 0x{vendor_id:04X}:0x{product_id:04X} with serial {serial} (present: {})",
                        if seen.is_empty() { "none".to_owned() } else { seen.join(", ") }
                    ),
                )
            })?;
        let number = info
            .interfaces()
            .find(|i| (i.class(), i.subclass()) == USBTMC_CLASS)
            .map(|i| i.interface_number())
            .ok_or_else(|| {
                other("the device has no USBTMC interface (class 0xFE, subclass 0x03)".into())
            })?;
        let device = info.open().wait().map_err(io::Error::from)?;
        let interface = device
            .detach_and_claim_interface(number)
            .wait()
            .map_err(io::Error::from)?;
        let descriptor = interface
            .descriptor()
            .ok_or_else(|| other("the USBTMC interface has no descriptor".into()))?;
        let bulk = |direction_in: bool| {
            descriptor
                .endpoints()
                .find(|e| {
                    e.transfer_type() == TransferType::Bulk
                        && (e.address() & 0x80 != 0) == direction_in
                })
                .map(|e| (e.address(), e.max_packet_size()))
        };
        let (out_address, max_packet) = bulk(false)
            .ok_or_else(|| other("the USBTMC interface has no bulk-OUT endpoint".into()))?;
        let (in_address, _) = bulk(true)
            .ok_or_else(|| other("the USBTMC interface has no bulk-IN endpoint".into()))?;
        let out = interface
            .endpoint::<Bulk, Out>(out_address)
            .map_err(io::Error::from)?;
        let input = interface
            .endpoint::<Bulk, In>(in_address)
            .map_err(io::Error::from)?;
        Ok(UsbtmcLink {
            out,
            input,
            max_packet: max_packet.max(64),
            tag: 0,
            inbox: VecDeque::new(),
            _interface: interface,
        })
    }

    fn send(&mut self, bytes: &[u8], timeout: Duration) -> io::Result<()> {
        let mut buffer = Buffer::new(bytes.len());
        buffer.extend_from_slice(bytes);
        let completion = self.out.transfer_blocking(buffer, timeout);
        completion.status.map_err(|e| match e {
            nusb::transfer::TransferError::Cancelled => io::ErrorKind::TimedOut.into(),
            other => io::Error::from(other),
        })
    }
}

impl Link for UsbtmcLink {
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        if self.inbox.is_empty() {
            self.tag = next_tag(self.tag);
            let max = buf.len().max(4096);
            self.send(&request_dev_dep_msg_in(self.tag, max as u32), timeout)?;
            let length = (12 + max + 3).div_ceil(self.max_packet) * self.max_packet;
            let completion = self.input.transfer_blocking(Buffer::new(length), timeout);
            let data = completion.buffer.into_vec();
            completion.status.map_err(|e| match e {
                nusb::transfer::TransferError::Cancelled => io::ErrorKind::TimedOut.into(),
                other => io::Error::from(other),
            })?;
            let (data, _eom) = parse_dev_dep_msg_in(&data, self.tag)
                .map_err(|reason| io::Error::new(io::ErrorKind::InvalidData, reason))?;
            if data.is_empty() {
                return Err(io::ErrorKind::TimedOut.into());
            }
            self.inbox.extend(data);
        }
        let n = buf.len().min(self.inbox.len());
        for (slot, byte) in buf.iter_mut().zip(self.inbox.drain(..n)) {
            *slot = byte;
        }
        Ok(n)
    }

    fn write_all(&mut self, bytes: &[u8], timeout: Duration) -> io::Result<()> {
        self.tag = next_tag(self.tag);
        let message = dev_dep_msg_out(self.tag, bytes, true);
        self.send(&message, timeout)
    }

    fn clear_input(&mut self) -> io::Result<()> {
        self.inbox.clear();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_follow_the_usbtmc_layout() {
        // "*IDN?\n", bTag 1, EOM: header, six data bytes, two of padding.
        assert_eq!(
            dev_dep_msg_out(1, b"*IDN?\n", true),
            [1, 1, 0xFE, 0, 6, 0, 0, 0, 1, 0, 0, 0, b'*', b'I', b'D', b'N', b'?', b'\n', 0, 0]
        );
        assert_eq!(
            request_dev_dep_msg_in(2, 4096),
            [2, 2, 0xFD, 0, 0x00, 0x10, 0, 0, 0, 0, 0, 0]
        );
        let reply = [2u8, 2, 0xFD, 0, 2, 0, 0, 0, 1, 0, 0, 0, b'1', b'\n', 0, 0];
        assert_eq!(
            parse_dev_dep_msg_in(&reply, 2).unwrap(),
            (b"1\n".to_vec(), true)
        );
        assert!(parse_dev_dep_msg_in(&reply, 3)
            .unwrap_err()
            .contains("bTag"));
        assert!(parse_dev_dep_msg_in(&reply[..8], 2).is_err());
        let mut short = reply;
        short[4] = 9;
        assert!(parse_dev_dep_msg_in(&short, 2)
            .unwrap_err()
            .contains("TransferSize"));
        assert_eq!(next_tag(255), 1);
        assert_eq!(next_tag(7), 8);
    }
}
