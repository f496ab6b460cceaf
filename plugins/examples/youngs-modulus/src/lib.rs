//! Young's modulus (GPa), with the prompt of the paper's supplement (Fig. ym_prompt): the
//! materials are fixed by the graph (the density dictionary's), as the paper does.

n2p_plugin_sdk::simple_property! {
    name: "youngs_modulus",
    version: "0.1.0",
    description: "Young's modulus in GPa (NeRF2Physics supplement)",
    unit: "GPa",
    k: 5,
    temperature: 0.01,
    integrated: false,
    system_prompt: "You will be provided with captions that each describe an image of an object, along with a set of possible materials used to make the object. For each material, estimate the Young's modulus (in GPa) of that material in the object. You may provide a range of values for the Young's modulus instead of a single value.\n\nFormat Requirement:\nYou must provide your answer as a list of {k} (material: Young's modulus) pairs, each separated by a semi-colon (;). Do not include any other text in your answer, as it will be parsed by a code script later. Your answer must look like:\n(material 1: low-high GPa);(material 2: low-high GPa);(material 3: low-high GPa);(material 4: low-high GPa);(material 5: low-high GPa)",
    user_message: "Caption: \"{caption}\" Materials: \"{materials}\"",
}
