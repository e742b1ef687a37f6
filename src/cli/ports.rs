//! `mwr ports`: the serial ports, read from sysfs (no libudev).

use tokio_serial::SerialPortType;

/// Prints one line per port: path, kind, and for USB the ids and names
/// that tell a Pico (2e8a) or a USB-serial adapter apart.
pub fn run() -> anyhow::Result<()> {
    // Without sysfs (some containers) the enumeration would panic; say so instead.
    if cfg!(target_os = "linux") && !std::path::Path::new("/sys/class/tty").is_dir() {
        anyhow::bail!("/sys/class/tty is not available here: serial ports cannot be listed (a container?)");
    }
    let mut ports = tokio_serial::available_ports()?;
    ports.sort_by(|a, b| a.port_name.cmp(&b.port_name));
    if ports.is_empty() {
        println!(
            "no serial ports found: plug the board in (a Pico shows up as /dev/ttyACM0, a USB-serial adapter as /dev/ttyUSB0)"
        );
    }
    for p in ports {
        let kind = match p.port_type {
            SerialPortType::UsbPort(u) => {
                let names = [u.manufacturer, u.product, u.serial_number.map(|s| format!("serial {s}"))]
                    .into_iter()
                    .flatten()
                    .collect::<Vec<_>>()
                    .join(", ");
                let hint = if u.vid == 0x2e8a { "  ← Raspberry Pi (Pico)" } else { "" };
                format!("USB {:04x}:{:04x} {names}{hint}", u.vid, u.pid)
            }
            SerialPortType::PciPort => "PCI".into(),
            SerialPortType::BluetoothPort => "Bluetooth".into(),
            SerialPortType::Unknown => "serial".into(),
        };
        println!("{:<16} {kind}", p.port_name);
    }
    Ok(())
}
