//! From a [`Resource`] to an open [`Link`]: the one place that knows every kind of link
//! (serial port, raw TCP socket, VXI-11, USBTMC, GPIB through an adapter).

use crate::error::{Error, Result};
use crate::link::{connect_tcp, open_serial, Link, SerialLink, SocketLink};
use crate::resource::{GpibAdapter, Resource};
use crate::settings::PortSettings;

/// Opens the link `resource` names with `settings` (serial line settings, timeouts, the GPIB
/// adapter). `shown` is how errors name it.
pub fn open(resource: &Resource, settings: &PortSettings, shown: &str) -> Result<Box<dyn Link>> {
    let open_error = |reason: String| Error::Open {
        port: shown.to_owned(),
        reason,
    };
    match resource {
        Resource::Serial { path } => Ok(Box::new(SerialLink::new(open_serial(
            path, settings, shown,
        )?))),
        Resource::Socket { host, port } => {
            let stream = connect_tcp(host, *port, settings.timeout()).map_err(open_error)?;
            Ok(Box::new(SocketLink::new(stream)))
        }
        Resource::Vxi11 { host, device } => {
            crate::vxi11::Vxi11Link::open(host, device, settings.timeout())
                .map(|link| Box::new(link) as Box<dyn Link>)
                .map_err(|e| open_error(e.to_string()))
        }
        Resource::Usbtmc {
            vendor_id,
            product_id,
            serial,
        } => crate::usbtmc::UsbtmcLink::open(*vendor_id, *product_id, serial)
            .map(|link| Box::new(link) as Box<dyn Link>)
            .map_err(|e| open_error(e.to_string())),
        Resource::Gpib { address, secondary } => {
            let adapter_text = settings.gpib_adapter.as_deref().ok_or_else(|| Error::Config {
                port: shown.to_owned(),
                reason: "a GPIB resource needs gpib_adapter = \"prologix:<serial port>\" (or ar488:)"
                    .into(),
            })?;
            let adapter: GpibAdapter = adapter_text.parse().map_err(|e| Error::Config {
                port: shown.to_owned(),
                reason: format!("{e}"),
            })?;
            crate::prologix::PrologixLink::open(&adapter, *address, *secondary, settings, shown)
                .map(|link| Box::new(link) as Box<dyn Link>)
        }
    }
}

/// [`shown_name`] of the connection `text` names (a serial path or a resource name; text that
/// is neither is shown as it is).
pub fn shown_name_of(text: &str, settings: &PortSettings) -> String {
    text.parse::<Resource>()
        .map_or_else(|_| text.to_owned(), |r| shown_name(&r, settings))
}

/// How a resource is named in errors: the resource, and for GPIB the adapter it goes through.
pub fn shown_name(resource: &Resource, settings: &PortSettings) -> String {
    match (resource, &settings.gpib_adapter) {
        (Resource::Gpib { .. }, Some(adapter)) => format!("{resource} via {adapter}"),
        _ => resource.to_string(),
    }
}
