//! Opening devices on whatever this machine has: errors instead of panics, adapters named.

use ponnet_device::{
    DeviceChoice, DeviceError, GraphicsApi, WgpuSelector, list_adapters, open, testing,
};

#[test]
fn cpu_devices_open_without_an_adapter() {
    for choice in [DeviceChoice::Flex, DeviceChoice::NdArray] {
        let device = open(&choice).unwrap();
        assert!(device.adapter.is_none() && device.warning().is_none());
        assert!(device.describe().contains("CPU"), "{}", device.describe());
    }
}

#[test]
fn an_index_past_the_adapter_list_is_an_error_naming_it() {
    let n = list_adapters().len();
    let err = open(&DeviceChoice::Wgpu(WgpuSelector::Index(n))).unwrap_err();
    assert!(
        matches!(err, DeviceError::NoSuchAdapter { index, .. } if index == n),
        "{err}"
    );
    assert!(
        err.to_string()
            .contains(&format!("adapter {n} does not exist")),
        "{err}"
    );
}

#[test]
fn every_listed_adapter_and_every_api_opens_or_fails_cleanly() {
    for (i, listed) in list_adapters().iter().enumerate() {
        match open(&DeviceChoice::Wgpu(WgpuSelector::Index(i))) {
            Ok(device) => {
                let adapter = device
                    .adapter
                    .clone()
                    .expect("a wgpu device names its adapter");
                assert_eq!((&adapter.name, adapter.api), (&listed.name, listed.api));
                assert_eq!(device.warning().is_some(), adapter.is_software());
                testing::notice(&format!("wgpu:{i} opened: {}", device.describe()));
            }
            Err(e) => testing::notice(&format!("wgpu:{i} ({listed}) did not open: {e}")),
        }
    }
    for api in GraphicsApi::ALL {
        let choice = DeviceChoice::Wgpu(WgpuSelector::Api(api));
        match open(&choice) {
            Ok(device) => assert_eq!(device.adapter.unwrap().api, api),
            Err(e) => assert!(e.to_string().contains(&format!("'{choice}'")), "{e}"),
        }
        // A second open returns the first answer (a runtime starts once per process).
        assert_eq!(open(&choice).is_ok(), open(&choice).is_ok());
    }
}
