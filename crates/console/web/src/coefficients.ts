// The 12 coefficients' names and the API's field indices (u0_v[i], k_v_per_g[j]).
import type { Coefficients } from "../gen/trical/v1/bench_pb";

export const AXES = ["x", "y", "z"];

export interface CoefName {
  /** u0_v[0] .. k_v_per_g[8]: the proto field and index. */
  field: string;
  /** U0x, Kxy, ... */
  label: string;
  unit: "V" | "V/g";
}

/** In the CLI's order: U0x, U0y, U0z, Kxx, Kxy, ..., Kzz. */
export const COEFFICIENTS: CoefName[] = [
  ...AXES.map((a, i) => ({ field: `u0_v[${i}]`, label: `U0${a}`, unit: "V" as const })),
  ...AXES.flatMap((r, i) => AXES.map((c, j) => ({ field: `k_v_per_g[${i * 3 + j}]`, label: `K${r}${c}`, unit: "V/g" as const }))),
];

/** U0x..U0z, Kxx..Kzz as 12 numbers, or [] when the message lacks some. */
export function flat(c: Coefficients | undefined): number[] {
  if (!c) return [];
  const v = [...c.u0V, ...c.kVPerG];
  return v.length === 12 ? v : [];
}
