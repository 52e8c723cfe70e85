//! `handmocap devices`: what can be connected, including why USB is unavailable when it is.

use handmocap_session::device::list_devices;

#[derive(Debug, clap::Args)]
pub struct DevicesArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &DevicesArgs) -> anyhow::Result<()> {
    let listing = list_devices();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&listing)?);
        return Ok(());
    }
    if let Some(reason) = &listing.usb_unavailable {
        println!("USB: unavailable, {reason}; only the simulator can be used.");
    }
    for d in &listing.devices {
        println!("{:<4} {:<14} {}", d.kind, d.serial, d.description);
    }
    Ok(())
}
