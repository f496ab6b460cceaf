//! The binding contract between the kernels and the host, read from the WGSL itself with naga's
//! reflection: every group's bindings, with the variable's name, its access, and its size (a
//! uniform's struct) or element stride (a storage array). Bind-group layouts are built from it,
//! and bind groups name each buffer by the WGSL variable it fills, so a binding number or a
//! read-only flag is written once, in the shader, and a buffer bound to the wrong variable is
//! refused when its size cannot be that variable's.

use std::collections::BTreeMap;

/// The one shader module: the network's kernels, then the resident loop's, which share its
/// functions and group 0.
pub(crate) const SOURCE: &str = concat!(include_str!("field.wgsl"), "\n", include_str!("resident.wgsl"));

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    /// A uniform struct of `size` bytes.
    Uniform { size: u64 },
    /// A storage array of elements `stride` bytes apart.
    Storage { read_only: bool, stride: u64 },
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Binding {
    pub name: String,
    pub kind: Kind,
}

/// Each group's bindings by number, and each uniform struct's members' offsets by name.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Contract {
    groups: BTreeMap<u32, BTreeMap<u32, Binding>>,
    members: BTreeMap<String, Vec<(String, u64)>>,
}

impl Contract {
    /// The contract the WGSL in `source` declares, or why it cannot be read.
    pub(crate) fn parse(source: &str) -> Result<Self, String> {
        let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).map_err(|e| e.to_string())?;
        let mut groups: BTreeMap<u32, BTreeMap<u32, Binding>> = BTreeMap::new();
        let mut members = BTreeMap::new();
        for (_, var) in module.global_variables.iter() {
            let Some(rb) = &var.binding else { continue };
            let name = var.name.clone().unwrap_or_default();
            let kind = match var.space {
                naga::AddressSpace::Uniform => {
                    if let naga::TypeInner::Struct { members: m, .. } = &module.types[var.ty].inner {
                        let offsets = m.iter().map(|m| (m.name.clone().unwrap_or_default(), u64::from(m.offset))).collect();
                        members.insert(name.clone(), offsets);
                    }
                    Kind::Uniform { size: u64::from(layouter[var.ty].size) }
                }
                naga::AddressSpace::Storage { access } => {
                    let stride = match &module.types[var.ty].inner {
                        naga::TypeInner::Array { stride, .. } => u64::from(*stride),
                        _ => u64::from(layouter[var.ty].size),
                    };
                    Kind::Storage { read_only: !access.contains(naga::StorageAccess::STORE), stride }
                }
                other => return Err(format!("`{name}` is in {other:?}, which the host does not bind")),
            };
            if groups.entry(rb.group).or_default().insert(rb.binding, Binding { name: name.clone(), kind }).is_some() {
                return Err(format!("two variables at @group({}) @binding({})", rb.group, rb.binding));
            }
        }
        Ok(Self { groups, members })
    }

    /// The shipped kernels' contract, read once per process.
    pub(crate) fn shipped() -> Result<&'static Contract, String> {
        static SHIPPED: std::sync::OnceLock<Result<Contract, String>> = std::sync::OnceLock::new();
        SHIPPED.get_or_init(|| Contract::parse(SOURCE)).as_ref().map_err(Clone::clone)
    }

    pub(crate) fn group(&self, group: u32) -> impl Iterator<Item = (u32, &Binding)> {
        self.groups.get(&group).into_iter().flatten().map(|(b, binding)| (*b, binding))
    }

    /// The layout entries of `group`, in binding order.
    pub(crate) fn layout_entries(&self, group: u32) -> Vec<wgpu::BindGroupLayoutEntry> {
        self.group(group)
            .map(|(binding, b)| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: match b.kind {
                        Kind::Uniform { .. } => wgpu::BufferBindingType::Uniform,
                        Kind::Storage { read_only, .. } => wgpu::BufferBindingType::Storage { read_only },
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect()
    }

    /// Binding numbers for buffers given by the names of the variables they fill (with their
    /// sizes in bytes): every binding of `group` exactly once, no other name, and each size one
    /// its variable can have (a whole number of its elements; at least its uniform struct).
    pub(crate) fn place<B: Copy>(&self, group: u32, named: &[(&str, B, u64)]) -> Result<Vec<(u32, B)>, String> {
        let mut placed = Vec::with_capacity(named.len());
        let mut seen = BTreeMap::new();
        for &(name, buffer, size) in named {
            let Some((binding, b)) = self.group(group).find(|(_, b)| b.name == name) else {
                return Err(format!("group {group} has no variable `{name}`"));
            };
            if seen.insert(binding, name).is_some() {
                return Err(format!("`{name}` is bound twice"));
            }
            let fits = match b.kind {
                Kind::Uniform { size: need } => size >= need,
                Kind::Storage { stride, .. } => stride == 0 || size % stride == 0,
            };
            if !fits {
                return Err(format!("a buffer of {size} bytes cannot be `{name}` ({:?})", b.kind));
            }
            placed.push((binding, buffer));
        }
        if let Some((_, b)) = self.group(group).find(|(binding, _)| !seen.contains_key(binding)) {
            return Err(format!("group {group}: nothing is bound to `{}`", b.name));
        }
        placed.sort_by_key(|(binding, _)| *binding);
        Ok(placed)
    }

    /// Where each member of the uniform `name` starts, by member name.
    #[cfg(test)]
    pub(crate) fn uniform_members(&self, name: &str) -> Option<&[(String, u64)]> {
        self.members.get(name).map(Vec::as_slice)
    }

    #[cfg(test)]
    pub(crate) fn uniform_size(&self, name: &str) -> Option<u64> {
        self.groups.values().flat_map(|g| g.values()).find(|b| b.name == name).and_then(|b| match b.kind {
            Kind::Uniform { size } => Some(size),
            Kind::Storage { .. } => None,
        })
    }
}

/// A bind group of whole buffers, each named by the variable it fills (see [`Contract::place`]).
/// A list that breaks the contract is a bug in this crate, caught by its tests.
pub(crate) fn bind_named(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    group: u32,
    named: &[(&str, &wgpu::Buffer)],
) -> Result<wgpu::BindGroup, crate::GpuError> {
    let contract = Contract::shipped().map_err(crate::GpuError::Contract)?;
    let sized: Vec<(&str, &wgpu::Buffer, u64)> = named.iter().map(|(n, b)| (*n, *b, b.size())).collect();
    let placed = contract.place(group, &sized).map_err(|e| crate::GpuError::Contract(format!("{label}: {e}")))?;
    let entries: Vec<wgpu::BindGroupEntry<'_>> =
        placed.iter().map(|(binding, b)| wgpu::BindGroupEntry { binding: *binding, resource: b.as_entire_binding() }).collect();
    Ok(device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout, entries: &entries }))
}

#[cfg(test)]
mod tests {
    use std::mem::{offset_of, size_of};

    use super::*;

    fn shipped() -> &'static Contract {
        Contract::shipped().unwrap_or_else(|e| panic!("the shipped WGSL: {e}"))
    }

    /// Group 0 as `Field::run` binds it: each buffer by the variable it fills, with a size.
    fn group0(sizes: &[(&'static str, u64)]) -> Vec<(&'static str, usize, u64)> {
        sizes.iter().enumerate().map(|(i, (n, s))| (*n, i, *s)).collect()
    }

    const GROUP0: [(&str, u64); 14] = [
        ("cfg", 128),
        ("params", 400),
        ("grads", 400),
        ("adam_m", 400),
        ("adam_v", 400),
        ("pos_dt", 1600),
        ("dirs", 1600),
        ("out_s", 1600),
        ("grad_s", 1600),
        ("ray_span", 80),
        ("ray_bg", 160),
        ("ray_target", 160),
        ("ray_loss", 40),
        ("sample_meta", 16),
    ];

    #[test]
    fn the_shipped_kernels_declare_four_groups_with_the_access_the_host_relies_on() {
        let c = shipped();
        let count = |g| c.group(g).count();
        assert_eq!((count(0), count(1), count(2), count(3)), (14, 14, 5, 2));
        let read_only: Vec<&str> =
            c.group(0).filter(|(_, b)| matches!(b.kind, Kind::Storage { read_only: true, .. })).map(|(_, b)| b.name.as_str()).collect();
        assert_eq!(read_only, ["pos_dt", "dirs", "ray_span", "ray_bg", "ray_target"]);
        let entries = c.layout_entries(1);
        assert_eq!(entries.len(), 14);
        assert!(matches!(entries[0].ty, wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, .. }));
    }

    #[test]
    fn buffers_bound_by_name_land_on_their_variables_whatever_the_order() {
        let c = shipped();
        let mut named = group0(&GROUP0);
        named.reverse();
        let placed = c.place(0, &named).expect("the contract");
        let by_binding: Vec<usize> = placed.iter().map(|(_, i)| *i).collect();
        assert_eq!(by_binding, (0..14).collect::<Vec<_>>(), "each buffer at its variable's binding");
        // The WGSL is the one place a binding number is written: swap two there and the
        // buffers follow.
        let swapped = SOURCE
            .replace("@group(0) @binding(5) var<storage, read> pos_dt", "@group(0) @binding(99) var<storage, read> pos_dt")
            .replace("@group(0) @binding(6) var<storage, read> dirs", "@group(0) @binding(5) var<storage, read> dirs")
            .replace("@group(0) @binding(99) var<storage, read> pos_dt", "@group(0) @binding(6) var<storage, read> pos_dt");
        assert_ne!(swapped, SOURCE);
        let placed = Contract::parse(&swapped).expect("parses").place(0, &group0(&GROUP0)).expect("the contract");
        assert_eq!((placed[5].1, placed[6].1), (6, 5), "`dirs` now at 5 and `pos_dt` at 6");
    }

    #[test]
    fn two_buffers_swapped_a_missing_one_or_a_stranger_are_refused() {
        let c = shipped();
        // ray_loss (f32s) and ray_bg (vec4s) swapped: 40 bytes cannot be vec4<f32>s of 16.
        let mut swapped = GROUP0;
        swapped[10].1 = 40;
        swapped[12].1 = 160 + 4;
        let e = c.place(0, &group0(&swapped)).expect_err("refused");
        assert!(e.contains("cannot be `ray_bg`"), "{e}");
        let e = c.place(0, &group0(&GROUP0[..13])).expect_err("refused");
        assert!(e.contains("nothing is bound to `sample_meta`"), "{e}");
        let mut twice = group0(&GROUP0);
        twice[13].0 = "ray_loss";
        assert!(c.place(0, &twice).expect_err("refused").contains("bound twice"));
        let mut stranger = group0(&GROUP0);
        stranger[0].0 = "config";
        assert!(c.place(0, &stranger).expect_err("refused").contains("no variable `config`"));
        let mut small = group0(&GROUP0);
        small[0].2 = 16;
        assert!(c.place(0, &small).expect_err("refused").contains("cannot be `cfg`"), "a uniform smaller than its struct");
    }

    /// The host's uniform structs against the WGSL's: the same size, and each named value at the
    /// offset the shader reads it from.
    #[test]
    fn uniform_structs_match_their_wgsl_layout() {
        let c = shipped();
        let check = |wgsl: &str, rust_size: usize, fields: &[(&str, usize)]| {
            assert_eq!(c.uniform_size(wgsl), Some(rust_size as u64), "size of `{wgsl}`");
            let members = c.uniform_members(wgsl).unwrap_or_else(|| panic!("`{wgsl}` is a uniform struct"));
            for (name, offset) in fields {
                let found = members.iter().find(|(m, _)| m == name).map(|(_, o)| *o);
                assert_eq!(found, Some(*offset as u64), "`{wgsl}.{name}`");
            }
        };
        use crate::Cfg;
        check(
            "cfg",
            size_of::<Cfg>(),
            &[
                ("levels", offset_of!(Cfg, levels)),
                ("features", offset_of!(Cfg, features)),
                ("table", offset_of!(Cfg, table)),
                ("hidden", offset_of!(Cfg, hidden)),
                ("geo", offset_of!(Cfg, geo)),
                ("enc_dim", offset_of!(Cfg, enc_dim)),
                ("count", offset_of!(Cfg, count)),
                ("n_rays", offset_of!(Cfg, n_rays)),
                ("d1", offset_of!(Cfg, d1)),
                ("d2", offset_of!(Cfg, d2)),
                ("c1", offset_of!(Cfg, c1)),
                ("c2", offset_of!(Cfg, c2)),
                ("c3", offset_of!(Cfg, c3)),
                ("total", offset_of!(Cfg, total)),
                ("lr", offset_of!(Cfg, lr)),
                ("step", offset_of!(Cfg, step)),
                ("res", offset_of!(Cfg, res)),
            ],
        );
        for (wgsl, size, fields) in crate::resident::uniform_layouts() {
            check(wgsl, size, &fields);
        }
    }
}
