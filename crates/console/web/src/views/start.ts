// Start view: the StartRunRequest form; refusals shown beside the field the daemon names.
import { actionButton } from "../access";
import { client, errorText, isAbort, refusedField } from "../api";
import { field, h, select, setText } from "../dom";
import type { Route } from "../router";

export function startView(root: HTMLElement, route: Route, signal: AbortSignal): void {
  const error = h("p", { class: "error", testid: "start-error", role: "alert" });
  const text = (testid: string, attrs: Record<string, unknown> = {}) => h("input", { type: "text", testid, name: testid, ...attrs });
  const unit = text("start-unit", { required: true, maxlength: 64, autocomplete: "off" });
  const operator = text("start-operator", { required: true, maxlength: 128 });
  const plan = select({ testid: "start-plan" }, [["standard", "standard"], ["extended", "extended"], ["check", "check"], ["custom", "custom"]], "standard");
  const custom = text("start-custom-plan", { placeholder: "M1:0,90;M2:0,90", maxlength: 8192 });
  const customRow = h("div", { class: "field", hidden: true }, h("label", null, h("span", { class: "label" }, "custom plan (mounting:angles in °; …)"), custom));
  const solver = select({ testid: "start-solver" }, [["", "plan default"], ["closed-form", "closed-form"], ["least-squares", "least-squares"], ["mounting-aware", "mounting-aware"]]);
  const model = select({ testid: "start-model" }, [["", "plan default"], ["linear", "linear"], ["second-order", "second-order"], ["auto", "auto"]]);
  const setPoints = text("start-set-points", { placeholder: "10,30", inputmode: "decimal" });
  const order = select({ testid: "start-order" }, [["", "default (serpentine)"], ["serpentine", "serpentine"], ["mounting-major", "mounting-major"], ["temperature-major", "temperature-major"]]);
  const notes = h("textarea", { testid: "start-notes", rows: 3, maxlength: 4096 });
  const customer = text("start-customer", { maxlength: 256 });
  const address = text("start-customer-address", { maxlength: 256 });
  const orderRef = text("start-order-reference", { maxlength: 256 });
  const manufacturer = text("start-manufacturer", { maxlength: 256 });
  const itemModel = text("start-item-model", { maxlength: 256 });
  const condition = text("start-condition", { maxlength: 256 });
  const receipt = h("input", { type: "date", testid: "start-receipt-date" });

  plan.addEventListener("change", () => {
    customRow.hidden = plan.value !== "custom";
  });

  const form = h(
    "form",
    { class: "start-form", novalidate: true },
    h(
      "fieldset",
      null,
      h("legend", null, "Run"),
      field("unit serial", unit, "unit_serial"),
      field("operator", operator, "operator"),
      field("plan", plan),
      customRow,
      h("span", { class: "field-error", testid: "error-plan", role: "alert" }),
      field("solver", solver, "solver"),
      field("model", model, "model"),
      field("chamber set points (°C)", setPoints, "set_points_c", "comma separated, e.g. 10,30; empty: no temperature control"),
      field("order (with set points)", order, "order"),
      field("notes", notes, "notes"),
    ),
    h(
      "fieldset",
      null,
      h("legend", null, "Certificate (optional)"),
      field("customer (empty: in-house)", customer, "customer"),
      field("customer address", address, "customer_address"),
      field("order reference", orderRef, "order_reference"),
      field("manufacturer", manufacturer, "manufacturer"),
      field("item model", itemModel, "item_model"),
      field("condition on receipt", condition, "condition"),
      field("date of receipt", receipt, "receipt_date"),
    ),
  );

  const clearErrors = () => {
    setText(error, "");
    for (const el of form.querySelectorAll(".field-error")) setText(el, "");
  };
  const showFieldError = (name: string, msg: string) => {
    const el = form.querySelector(`[data-testid="error-${name}"]`);
    if (el) setText(el, msg);
  };

  const submit = actionButton("Start run", "start-submit", route.query, () => {
    clearErrors();
    const raw = setPoints.value.trim();
    const points: number[] = [];
    if (raw) {
      for (const part of raw.split(/[,;\s]+/).filter(Boolean)) {
        const v = Number(part);
        if (!Number.isFinite(v)) {
          const msg = `set_points_c: "${part}" is not a number`;
          showFieldError("set_points_c", msg);
          setText(error, msg);
          return;
        }
        points.push(v);
      }
    }
    submit.enable(false);
    client
      .startRun(
        {
          unitSerial: unit.value.trim(),
          operator: operator.value.trim(),
          plan: plan.value === "custom" ? custom.value.trim() : plan.value,
          solver: solver.value,
          model: model.value,
          notes: notes.value,
          setPointsC: points,
          order: order.value,
          customer: customer.value.trim(),
          customerAddress: address.value.trim(),
          orderReference: orderRef.value.trim(),
          manufacturer: manufacturer.value.trim(),
          itemModel: itemModel.value.trim(),
          condition: condition.value.trim(),
          receiptDate: receipt.value,
        },
        { signal },
      )
      .then(
        (run) => {
          location.hash = `#/run/${encodeURIComponent(run.id)}`;
        },
        (e) => {
          if (isAbort(e, signal)) return;
          submit.enable(true);
          const text = errorText(e);
          setText(error, text);
          const name = refusedField(e);
          if (name) showFieldError(name, text);
        },
      );
  }, { class: "act primary" });
  form.append(h("div", { class: "actions" }, submit.wrap));
  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    submit.button.click();
  });
  root.append(h("h1", null, "Start a run"), error, form);
}
