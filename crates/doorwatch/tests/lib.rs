//! Integration tests of the library, one module per family (each owned by its author).

mod dataset;
mod detect;
mod diagnose;
mod door;
mod estimate;
mod identify;
mod sim;
mod timed;

/// `model` without its directional test (as a model file of format 5 may be): the
/// comparison of the tests that measure what the test adds.
fn without_directional(model: &doorwatch::diagnose::DoorModel) -> doorwatch::diagnose::DoorModel {
    let mut value: serde_json::Value = serde_json::from_str(&model.to_json()).expect("json");
    value
        .as_object_mut()
        .expect("an object")
        .remove("directional")
        .expect("the model has a directional test");
    doorwatch::diagnose::DoorModel::from_json(&value.to_string()).expect("reload")
}
