/* arm_pd.c: a closed loop in C. The flexible two-link arm of examples/two_link_arm.yaml, integrated by
 * the IDAS driver that `symflex generate` writes (two_link_arm_idas.h), under a PD controller on
 * joint 1 through the scene's input tau1 (joint 2 is passive). No Python at run time.
 *
 * The controller is sampled at 1/DT and its torque held in between (a zero-order hold, as a digital
 * controller would): tau1 = kp (theta_ref(t) - theta1) - kd theta1_dot, clipped to the input's scene
 * bounds [-10, 10] N m. theta_ref moves from 0 to theta_f along a quintic (zero speed and acceleration
 * at both ends) in t_move seconds.
 *
 *   arm_pd [t_end [theta_f [kp [kd [t_move]]]]]   >  trajectory.csv
 *
 * (defaults 5 s, 0.5 rad, 4 N m/rad, 3 N m s/rad, 2 s) writes t, tau1, theta1, theta1_dot, theta2, tip_x,
 * tip_y, energy (the scene's outputs and the hub speed) at every sample. Joint 2 has no motor: the
 * controller damps the links' vibration through joint 1, but joint 2 keeps the slow turn its momentum
 * gives it (docs/embedding.md). Build: the CMakeLists.txt beside this file.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "two_link_arm_idas.h"
#include "two_link_arm_values.h"   /* the scene's p and x0 (symflex generate --values) */

#define DT 0.005       /* s, controller sample time */

static double reference(double t, double theta_f, double t_move) {
  double s = t >= t_move ? 1.0 : t / t_move;
  return theta_f * s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
}

static int index_of(const char *const *names, int n, const char *name) {
  int i;
  for (i = 0; i < n; ++i)
    if (!strcmp(names[i], name)) return i;
  return -1;
}

int main(int argc, char **argv) {
  double t_end = argc > 1 ? atof(argv[1]) : 5.0, theta_f = argc > 2 ? atof(argv[2]) : 0.5;
  double kp = argc > 3 ? atof(argv[3]) : 4.0, kd = argc > 4 ? atof(argv[4]) : 3.0;
  double t_move = argc > 5 ? atof(argv[5]) : 2.0;
  double x[TWO_LINK_ARM_NX], y[TWO_LINK_ARM_NY], tau, t;
  int i_q = index_of(two_link_arm_x_names, TWO_LINK_ARM_NX, "hub1.q");
  int i_u = index_of(two_link_arm_x_names, TWO_LINK_ARM_NX, "hub1.u");
  int out[5];
  const char *outputs[5] = {"theta1", "theta2", "tip_x", "tip_y", "energy"};
  long k, n = (long)(t_end / DT + 0.5);
  int i, rc;
  two_link_arm_idas *s;
  for (i = 0, rc = 0; i < 5; ++i) rc |= (out[i] = index_of(two_link_arm_y_names, TWO_LINK_ARM_NY, outputs[i])) < 0;
  if (i_q < 0 || i_u < 0 || rc || n < 1) {
    fprintf(stderr, "arm_pd: the model lacks a state or output it needs, or t_end is too short\n");
    return 2;
  }
  if ((rc = two_link_arm_idas_create(&s, 1e-8, 1e-10, two_link_arm_p_scene))) {
    fprintf(stderr, "arm_pd: %s\n", two_link_arm_idas_strerror(rc));
    return 1;
  }
  for (i = 0; i < TWO_LINK_ARM_NX; ++i) x[i] = two_link_arm_x0_scene[i];
  printf("t,tau1,theta1,theta1_dot,theta2,tip_x,tip_y,energy\n");
  for (k = 0; k <= n; ++k) {
    t = (double)k * DT;
    tau = kp * (reference(t, theta_f, t_move) - x[i_q]) - kd * x[i_u];
    tau = tau > 10.0 ? 10.0 : tau < -10.0 ? -10.0 : tau;
    rc = k == 0 ? two_link_arm_idas_init(s, 0.0, x, &tau) : two_link_arm_idas_set_input(s, &tau);
    if (!rc) rc = two_link_arm_eval_outputs(&t, x, &tau, two_link_arm_p_scene, y) ? TWO_LINK_ARM_IDAS_EMODEL : 0;
    if (rc) break;
    printf("%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", t, tau, y[out[0]], x[i_u], y[out[1]], y[out[2]],
           y[out[3]], y[out[4]]);
    if (k < n && (rc = two_link_arm_idas_step_to(s, (double)(k + 1) * DT, x))) break;
  }
  if (rc) fprintf(stderr, "arm_pd: %s (%s)\n", two_link_arm_idas_message(s), two_link_arm_idas_strerror(rc));
  else fprintf(stderr, "arm_pd: %ld samples, %ld IDAS steps\n", n, two_link_arm_idas_num_steps(s));
  two_link_arm_idas_free(s);
  return rc ? 1 : 0;
}
