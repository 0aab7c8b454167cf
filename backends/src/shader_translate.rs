//! naga validation of generated WGSL and its translation to SPIR-V, MSL, HLSL and GLSL
//! (the compute entry point `main`), for tests, shader dumps and other APIs.

use naga::back::{glsl, hlsl, msl, spv};
use naga::valid::{Capabilities, ModuleInfo, ValidationFlags, Validator};
use naga::{AddressSpace, Module, ShaderStage};

/// The entry point every generated kernel module defines.
pub const ENTRY_POINT: &str = "main";

#[derive(Debug, thiserror::Error)]
pub enum ShaderError {
    /// The WGSL does not parse; the message is naga's diagnostic with the source excerpt.
    #[error("WGSL parse error:\n{0}")]
    Parse(String),
    /// The module parses but is invalid (types, uniformity, layout, ...).
    #[error("WGSL validation error:\n{0}")]
    Validation(String),
    #[error("translation to {target} failed: {message}")]
    Translate { target: &'static str, message: String },
}

/// The module translated for the other shading languages.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Translations {
    /// SPIR-V 1.0 words.
    pub spirv: Vec<u32>,
    /// Metal Shading Language 2.0 (buffer slot = WGSL binding order, sizes buffer last).
    pub msl: String,
    /// HLSL shader model 5.1 (register = binding, space = group).
    pub hlsl: String,
    /// GLSL 4.50 core (binding = WGSL binding order).
    pub glsl: String,
}

/// Parse and validate `wgsl` with all validation flags and the default capabilities.
pub fn validate(wgsl: &str) -> Result<(Module, ModuleInfo), ShaderError> {
    let module = naga::front::wgsl::parse_str(wgsl).map_err(|e| ShaderError::Parse(e.emit_to_string(wgsl)))?;
    let info = Validator::new(ValidationFlags::all(), Capabilities::default())
        .validate(&module)
        .map_err(|e| ShaderError::Validation(e.emit_to_string(wgsl)))?;
    Ok((module, info))
}

fn fail(target: &'static str, e: impl std::fmt::Display) -> ShaderError {
    ShaderError::Translate {
        target,
        message: e.to_string(),
    }
}

/// Validate `wgsl` and translate its compute entry point `main` to all four targets.
pub fn translate(wgsl: &str) -> Result<Translations, ShaderError> {
    let (module, info) = validate(wgsl)?;
    if !module
        .entry_points
        .iter()
        .any(|ep| ep.stage == ShaderStage::Compute && ep.name == ENTRY_POINT)
    {
        return Err(fail("any target", "the module has no compute entry point `main`"));
    }
    // Resolve `override`s to their defaults and keep only `main`.
    let (module, info) = naga::back::pipeline_constants::process_overrides(
        &module,
        &info,
        Some((ShaderStage::Compute, ENTRY_POINT)),
        &naga::back::PipelineConstants::default(),
    )
    .map_err(|e| fail("any target", e))?;
    let (module, info) = (module.as_ref(), info.as_ref());

    // Resource bindings in (group, binding) order: the slot numbering of MSL and GLSL.
    let mut bindings: Vec<(naga::ResourceBinding, bool)> = module
        .global_variables
        .iter()
        .filter_map(|(_, g)| {
            let mutable =
                matches!(g.space, AddressSpace::Storage { access } if access.contains(naga::StorageAccess::STORE));
            g.binding.map(|b| (b, mutable))
        })
        .collect();
    bindings.sort_by_key(|(b, _)| (b.group, b.binding));
    if bindings.len() > 255 {
        return Err(fail("MSL/GLSL", "more than 255 resource bindings"));
    }

    let spirv = {
        let options = spv::Options {
            flags: spv::WriterFlags::empty(),
            ..spv::Options::default()
        };
        let pipeline = spv::PipelineOptions {
            shader_stage: ShaderStage::Compute,
            entry_point: ENTRY_POINT.to_string(),
        };
        spv::write_vec(module, info, &options, Some(&pipeline)).map_err(|e| fail("SPIR-V", e))?
    };

    let msl = {
        let mut resources = msl::EntryPointResources::default();
        for (slot, (b, mutable)) in bindings.iter().enumerate() {
            resources.resources.insert(
                *b,
                msl::BindTarget {
                    buffer: Some(slot as u8),
                    mutable: *mutable,
                    ..Default::default()
                },
            );
        }
        resources.sizes_buffer = Some(bindings.len() as u8);
        let options = msl::Options {
            lang_version: (2, 0),
            per_entry_point_map: [(ENTRY_POINT.to_string(), resources)].into_iter().collect(),
            fake_missing_bindings: false,
            ..msl::Options::default()
        };
        let pipeline = msl::PipelineOptions {
            entry_point: Some((ShaderStage::Compute, ENTRY_POINT.to_string())),
            ..msl::PipelineOptions::default()
        };
        let (text, tinfo) = msl::write_string(module, info, &options, &pipeline).map_err(|e| fail("MSL", e))?;
        for name in tinfo.entry_point_names {
            name.map_err(|e| fail("MSL", e))?;
        }
        text
    };

    let hlsl = {
        let options = hlsl::Options::default();
        let pipeline = hlsl::PipelineOptions {
            entry_point: Some((ShaderStage::Compute, ENTRY_POINT.to_string())),
        };
        let mut text = String::new();
        let rinfo = hlsl::Writer::new(&mut text, &options, &pipeline)
            .write(module, info, None)
            .map_err(|e| fail("HLSL", e))?;
        for name in rinfo.entry_point_names {
            name.map_err(|e| fail("HLSL", e))?;
        }
        text
    };

    let glsl = {
        let mut options = glsl::Options {
            version: glsl::Version::Desktop(450),
            writer_flags: glsl::WriterFlags::empty(),
            ..glsl::Options::default()
        };
        for (slot, (b, _)) in bindings.iter().enumerate() {
            options.binding_map.insert(*b, slot as u8);
        }
        let pipeline = glsl::PipelineOptions {
            shader_stage: ShaderStage::Compute,
            entry_point: ENTRY_POINT.to_string(),
            multiview: None,
        };
        let mut text = String::new();
        glsl::Writer::new(
            &mut text,
            module,
            info,
            &options,
            &pipeline,
            naga::proc::BoundsCheckPolicies::default(),
        )
        .and_then(|mut w| w.write())
        .map_err(|e| fail("GLSL", e))?;
        text
    };

    Ok(Translations { spirv, msl, hlsl, glsl })
}

/// SPIR-V words as the little-endian bytes of a `.spv` file.
pub fn spirv_bytes(words: &[u32]) -> Vec<u8> {
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}
