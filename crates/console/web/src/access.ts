// Who may act: the caller's role, and the action buttons viewers see disabled (force=1 lifts it).
import { h, type Attrs } from "./dom";

let role = "";

export function setRole(r: string): void {
  role = r;
}

export function getRole(): string {
  return role;
}

const VIEWER_NOTE = "viewer token: read only";

/** Whether this page may act: an operator, or a test forcing the call with force=1 in the hash. */
export function mayAct(query: URLSearchParams): boolean {
  return role !== "viewer" || query.get("force") === "1";
}

/**
 * A button that acts on the bench (data-action). For a viewer it is disabled with a title and a
 * visible note beside it, unless `force=1`. `enabledFor` keeps it in step with the run's state.
 */
export function actionButton(
  label: string,
  testid: string,
  query: URLSearchParams,
  onclick: () => void,
  attrs: Attrs = {},
): { wrap: HTMLElement; button: HTMLButtonElement; enable: (ok: boolean) => void } {
  const allowed = mayAct(query);
  const button = h("button", { type: "button", testid, "data-action": testid, class: "act", ...attrs }, label);
  button.addEventListener("click", (ev) => {
    ev.preventDefault();
    if (!button.disabled) onclick();
  });
  const note = allowed ? null : h("span", { class: "viewer-note" }, VIEWER_NOTE);
  const enable = (ok: boolean) => {
    button.disabled = !(ok && allowed);
    if (!allowed) button.title = VIEWER_NOTE;
    else if (!ok) button.title = "not possible in this state";
    else button.removeAttribute("title");
  };
  enable(true);
  const wrap = h("span", { class: "action" }, button, note);
  return { wrap, button, enable };
}
