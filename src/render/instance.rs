//! The wgpu instance for headless rendering.

/// The instance for headless rendering: what `WGPU_BACKEND` and the other `WGPU_*`
/// variables ask for, with Vulkan made without the window-system (WSI) extensions that a
/// renderer with no window has no use for.
///
/// Why: with `VK_KHR_wayland_surface` enabled, Mesa's implicit device-select layer
/// (`VK_LAYER_MESA_device_select`, installed with lavapipe and every Mesa Vulkan driver)
/// calls `wl_display_connect` while listing the GPUs, to find the one driving the Wayland
/// display, and libwayland prints "error: XDG_RUNTIME_DIR is invalid or not set in the
/// environment." twice where that is unset (under systemd, over ssh) although nothing is
/// wrong. Without the WSI extensions the layer does not look for a display. The window
/// (`window.rs`) makes its own instance, with them.
///
/// A Vulkan-only instance would give up wgpu's choice across backends, so where OpenGL is
/// asked for as well and Vulkan has no better adapter than a CPU one, the adapters of both
/// are ranked as `request_adapter` ranks them and the better backend's instance is used. Any
/// failure falls back to the plain instance.
pub(super) fn headless_instance() -> wgpu::Instance {
    let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if !desc.backends.contains(wgpu::Backends::VULKAN) {
        return wgpu::Instance::new(desc);
    }
    let hal_desc = wgpu::hal::InstanceDescriptor {
        name: "endobridge",
        flags: desc.flags,
        memory_budget_thresholds: desc.memory_budget_thresholds,
        backend_options: desc.backend_options.clone(),
        telemetry: None,
        display: None,
    };
    let no_wsi: Box<wgpu::hal::vulkan::CreateInstanceCallback> = Box::new(|args| {
        const WSI: [&[u8]; 3] = [
            b"VK_KHR_wayland_surface",
            b"VK_KHR_xcb_surface",
            b"VK_KHR_xlib_surface",
        ];
        args.extensions.retain(|e| !WSI.contains(&e.to_bytes()));
    });
    // SAFETY: the callback only leaves out platform surface extensions. wgpu-hal checks its
    // list of enabled extensions before each use of them (`create_surface_from_wayland`,
    // `_xcb`, `_xlib` return an error when they are missing) and uses them nowhere else, and
    // no surface is ever made on this instance. The hal instance is valid and handed over
    // whole to `from_hal`, which owns it from then on.
    let vulkan =
        unsafe { wgpu::hal::vulkan::Instance::init_with_callback(&hal_desc, Some(no_wsi)) }
            .map(|hal| unsafe { wgpu::Instance::from_hal::<wgpu::hal::api::Vulkan>(hal) });
    let Ok(vulkan) = vulkan else {
        return wgpu::Instance::new(desc);
    };
    let others = desc.backends - wgpu::Backends::VULKAN;
    if others.is_empty() {
        return vulkan;
    }
    // request_adapter's ranking (wgpu-core `get_order`); on a tie the first backend, Vulkan
    let preference =
        wgpu::PowerPreference::from_env().unwrap_or(wgpu::PowerPreference::HighPerformance);
    let rank = |t: wgpu::DeviceType| match (t, preference) {
        (wgpu::DeviceType::DiscreteGpu, wgpu::PowerPreference::LowPower) => 2,
        (wgpu::DeviceType::IntegratedGpu, wgpu::PowerPreference::LowPower) => 1,
        (wgpu::DeviceType::DiscreteGpu, _) => 1,
        (wgpu::DeviceType::IntegratedGpu, _) => 2,
        (wgpu::DeviceType::Other, _) => 3,
        (wgpu::DeviceType::VirtualGpu, _) => 4,
        (wgpu::DeviceType::Cpu, _) => 5,
    };
    let best = |i: &wgpu::Instance, b: wgpu::Backends| {
        pollster::block_on(i.enumerate_adapters(b))
            .iter()
            .map(|a| rank(a.get_info().device_type))
            .min()
    };
    let on_vulkan = best(&vulkan, wgpu::Backends::VULKAN);
    if preference == wgpu::PowerPreference::None && on_vulkan.is_some()
        || on_vulkan.is_some_and(|r| r < 5)
    {
        return vulkan;
    }
    let rest = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: others,
        ..desc
    });
    match (on_vulkan, best(&rest, others)) {
        (Some(v), Some(o)) if o < v => rest,
        (None, Some(_)) => rest,
        _ => vulkan,
    }
}
