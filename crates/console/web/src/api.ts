// The trical.v1 client: transport with the bearer token, the token's storage, and error texts.
import { Code, ConnectError, createClient, type Client, type Interceptor, type Transport } from "@connectrpc/connect";
import { Bench } from "../gen/trical/v1/bench_pb";
import { callFailed, callSucceeded } from "./conn";

const TOKEN_KEY = "trical.token";

export function getToken(): string {
  try {
    return sessionStorage.getItem(TOKEN_KEY) ?? "";
  } catch {
    return "";
  }
}

export function setToken(token: string): void {
  try {
    sessionStorage.setItem(TOKEN_KEY, token);
  } catch {
    /* storage unavailable: the token lives for this page only */
  }
}

export function clearToken(): void {
  try {
    sessionStorage.removeItem(TOKEN_KEY);
  } catch {
    /* nothing stored */
  }
}

const auth: Interceptor = (next) => async (req) => {
  const token = getToken();
  if (token) req.header.set("authorization", `Bearer ${token}`);
  try {
    const res = await next(req);
    callSucceeded();
    return res;
  } catch (e) {
    callFailed(e);
    throw e;
  }
};

export let client: Client<typeof Bench>;

/** Creates the client over the transport `make` builds with the console's interceptors. */
export function initApi(make: (interceptors: Interceptor[]) => Transport): void {
  client = createClient(Bench, make([auth]));
}

/** PermissionDenied -> PERMISSION_DENIED. */
export function codeName(code: Code): string {
  const name = Code[code] ?? String(code);
  return name.replace(/([a-z])([A-Z])/g, "$1_$2").toUpperCase();
}

/** "PERMISSION_DENIED: a viewer token may only read and watch". */
export function errorText(e: unknown): string {
  const ce = ConnectError.from(e);
  return `${codeName(ce.code)}: ${ce.rawMessage}`;
}

export function errorCode(e: unknown): Code {
  return ConnectError.from(e).code;
}

/** Whether `e` is the cancellation of a call this page aborted (shown nowhere). */
export function isAbort(e: unknown, signal?: AbortSignal): boolean {
  if (signal?.aborted) return true;
  if (e instanceof DOMException && e.name === "AbortError") return true;
  return e instanceof ConnectError && e.code === Code.Canceled;
}

/** The proto field an INVALID_ARGUMENT names ("operator: is empty" -> operator), else null. */
export function refusedField(e: unknown): string | null {
  const ce = ConnectError.from(e);
  if (ce.code !== Code.InvalidArgument) return null;
  const m = /^([a-z][a-z0-9_]*)(?:\[\d+\])?(?:\.[a-z0-9_]+)*\s*:/.exec(ce.rawMessage);
  return m ? m[1] : null;
}

/** Whether retrying may help (the daemon is down or restarting), as opposed to a refusal. */
export function isTransient(e: unknown): boolean {
  const c = ConnectError.from(e).code;
  return c === Code.Unavailable || c === Code.Unknown || c === Code.Internal || c === Code.DeadlineExceeded || c === Code.Aborted || c === Code.Canceled || c === Code.ResourceExhausted;
}
