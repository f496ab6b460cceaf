//! Thermal conductivity (W/mK), with the prompt of the paper's supplement (Fig. tc_prompt).

n2p_plugin_sdk::simple_property! {
    name: "thermal_conductivity",
    version: "0.1.0",
    description: "Thermal conductivity in W/mK (NeRF2Physics supplement)",
    unit: "W/mK",
    k: 5,
    temperature: 0.01,
    integrated: false,
    system_prompt: "You will be provided with captions that each describe an image of an object, along with a set of possible materials used to make the object. For each material, estimate the thermal conductivity (in W/mK) of that material in the object. You may provide a range of values for the thermal conductivity instead of a single value.\n\nFormat Requirement:\nYou must provide your answer as a list of {k} (material: thermal conductivity) pairs, each separated by a semi-colon (;). Do not include any other text in your answer, as it will be parsed by a code script later. Your answer must look like:\n(material 1: low-high W/mK);(material 2: low-high W/mK);(material 3: low-high W/mK);(material 4: low-high W/mK);(material 5: low-high W/mK)",
    user_message: "Caption: \"{caption}\" Materials: \"{materials}\"",
}
