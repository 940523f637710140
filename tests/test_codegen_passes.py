"""The text passes derive/codegen.py runs over CasADi's C: what they fuse, and where they must not."""

import pytest

from derive.codegen import finite_outputs, fused_multiply_add, fused_sincos, hoisted_pointers, signed_power

HEAD = "static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {"


def body(*lines):
    return "\n".join(f"  {line}" for line in lines) + "\n"


def test_a_product_fuses_into_the_one_add_that_consumes_it():
    assert fused_multiply_add(body("a1=(a2*a3);", "a4=(a4+a1);")) == body("a4=usps_fma(a2,a3,a4);")
    assert fused_multiply_add(body("a1=(a2*a3);", "a4=(a5-a1);")) == body("a4=usps_fma(-a2,a3,a5);")
    assert fused_multiply_add(body("a1=(a2*a3);", "a4=(a1-a5);")) == body("a4=usps_fma(a2,a3,-a5);")
    assert fused_multiply_add(body("a1=casadi_sq(a2);", "a4=(a1+a5);")) == body("a4=usps_fma(a2,a2,a5);")


def test_casadi_reusing_the_factor_as_the_product_still_fuses():
    # a2 is overwritten by the product; without the multiply it keeps the factor the fma needs, and the
    # next line overwrites it anyway
    src = body("a2=(a2*a3);", "a4=(a4-a2);", "a2=(a5+a6);")
    assert fused_multiply_add(src) == body("a4=usps_fma(-a2,a3,a4);", "a2=(a5+a6);")


def test_no_fusion_where_the_product_or_its_factors_are_needed_elsewhere():
    read_again = body("a1=(a2*a3);", "a4=(a4+a1);", "a6=(a1*a7);")
    factor_changes = body("a1=(a2*a3);", "a2=(a8+a9);", "a4=(a4+a1);")
    not_an_add = body("a1=(a2*a3);", "a4=(a1/a5);")
    read_by_overwrite = body("a1=(a2*a3);", "a4=(a4+a1);", "a1=(a1+a7);")
    squared = body("a1=(a2*a3);", "a4=(a1+a1);")
    for src in (read_again, factor_changes, not_an_add, read_by_overwrite, squared):
        assert fused_multiply_add(src) == src


def test_sin_and_cos_of_one_value_share_one_call_and_tan_follows():
    src = HEAD + "\n" + body("a1=usps_sin(a0);", "a5=(a1*a1);", "a2=usps_cos(a0);", "a3=usps_tan(a0);") + "}\n"
    out = fused_sincos(src)
    assert out == (HEAD + "\n  casadi_real usps_s0, usps_c0;\n"
                   + body("usps_sincos(a0, &usps_s0, &usps_c0);", "a1=usps_s0;", "a5=(a1*a1);", "a2=usps_c0;",
                          "a3=usps_tan_sc(a0, usps_s0, usps_c0);") + "}\n")


def test_a_tan_before_the_pair_takes_its_value_too_and_the_call_moves_up_to_it():
    src = HEAD + "\n" + body("a3=usps_tan(a0);", "a5=(a3*a0);", "a1=usps_sin(a0);", "a2=usps_cos(a0);") + "}\n"
    out = fused_sincos(src)
    assert out == (HEAD + "\n  casadi_real usps_s0, usps_c0;\n"
                   + body("usps_sincos(a0, &usps_s0, &usps_c0);", "a3=usps_tan_sc(a0, usps_s0, usps_c0);",
                          "a5=(a3*a0);", "a1=usps_s0;", "a2=usps_c0;") + "}\n")
    # not across a new value of the argument
    moved = HEAD + "\n" + body("a3=usps_tan(a0);", "a0=(a0+a4);", "a1=usps_sin(a0);", "a2=usps_cos(a0);") + "}\n"
    assert "a3=usps_tan(a0);" in fused_sincos(moved)


def test_no_pair_across_a_new_value():
    changed = HEAD + "\n" + body("a1=usps_sin(a0);", "a0=(a0+a4);", "a2=usps_cos(a0);") + "}\n"
    overwritten_by_the_first = HEAD + "\n" + body("a0=usps_sin(a0);", "a2=usps_cos(a0);") + "}\n"
    tan_of_a_new_value = HEAD + "\n" + body("a0=usps_tan(a0);") + "}\n"
    for src in (changed, overwritten_by_the_first, tan_of_a_new_value):
        assert fused_sincos(src) == src


SIGN_HELPERS = ("static casadi_real casadi_sign(casadi_real x) { return x<0 ? -1 : x>0 ? 1 : x;}\n\n"
                "static casadi_real casadi_fabs(casadi_real x) {\n  return usps_fabs(x);\n}\n\n")


def test_sign_times_power_of_the_absolute_value_is_one_signed_power():
    src = SIGN_HELPERS + HEAD + "\n" + body("a2=casadi_sign(a1);", "a1=casadi_fabs(a1);", "a3=arg[6][18];",
                                            "a1=usps_pow(a1,a3);", "a2=(a2*a1);", "a4=(a4*a2);", "a1=(a5+a6);") + "}\n"
    # the helpers nothing calls any more go too (-Wunused-function)
    assert signed_power(src) == HEAD + "\n" + body("a3=arg[6][18];", "a2=usps_sig_pow(a1,a3);", "a4=(a4*a2);",
                                                   "a1=(a5+a6);") + "}\n"


def test_the_signed_power_is_found_without_variable_reuse_too():
    # the controller kernels are printed with a variable per value (derive/controllers.py KERNEL_OPTIONS)
    src = SIGN_HELPERS + HEAD + "\n" + body("a2=casadi_sign(a1);", "a3=casadi_fabs(a1);", "a4=arg[6][18];",
                                            "a5=usps_pow(a3,a4);", "a6=(a2*a5);", "a7=(a1*a6);") + "}\n"
    assert signed_power(src) == HEAD + "\n" + body("a4=arg[6][18];", "a6=usps_sig_pow(a1,a4);", "a7=(a1*a6);") + "}\n"
    sign_read_after = HEAD + "\n" + body("a2=casadi_sign(a1);", "a3=casadi_fabs(a1);", "a5=usps_pow(a3,a4);",
                                         "a6=(a2*a5);", "a7=(a2*a6);") + "}\n"
    with pytest.raises(AssertionError):
        signed_power(sign_read_after)


def test_a_power_that_is_not_sig_a_is_refused():
    signed_base = HEAD + "\n" + body("a1=usps_pow(a1,a3);") + "}\n"
    base_read_between = HEAD + "\n" + body("a2=casadi_sign(a1);", "a1=casadi_fabs(a1);", "a7=(a1+a3);",
                                           "a1=usps_pow(a1,a3);", "a2=(a2*a1);") + "}\n"
    power_read_after = HEAD + "\n" + body("a2=casadi_sign(a1);", "a1=casadi_fabs(a1);", "a1=usps_pow(a1,a3);",
                                          "a2=(a2*a1);", "a7=(a1+a2);") + "}\n"
    for src in (signed_base, base_read_between, power_read_after):
        with pytest.raises(AssertionError):
            signed_power(src)


def test_argument_and_result_pointers_are_read_once():
    src = HEAD + "\n" + body("a1=arg[6][2];", "a2=usps_sin(a1);", "res[1][0]=(a2+arg[0][1]);") + "}\n"
    assert hoisted_pointers(src) == (HEAD + "\n  const casadi_real* usps_arg0 = arg[0];"
                                     "\n  const casadi_real* usps_arg6 = arg[6];\n  casadi_real* usps_res1 = res[1];\n"
                                     + body("a1=usps_arg6[2];", "a2=usps_sin(a1);", "res1[0]=(a2+usps_arg0[1]);"
                                            .replace("res1", "usps_res1")) + "}\n")


def test_each_output_enters_the_zero_sum_the_kernel_returns():
    src = HEAD + "\n" + body("a1=(a2*a3);", "res[0][0]=a1;", "a4=usps_sin(a1);", "res[1][2]=a4;", "return 0;") + "}\n"
    assert finite_outputs(src) == (HEAD + "\n  casadi_real usps_z=USPS_R(0.);\n"
                                   + body("a1=(a2*a3);", "res[0][0]=a1;", "usps_z=usps_fma(a1,USPS_R(0.),usps_z);",
                                          "a4=usps_sin(a1);", "res[1][2]=a4;",
                                          "usps_z=usps_fma(a4,USPS_R(0.),usps_z);",
                                          "return usps_isfinite(usps_z) ? 0 : 1;") + "}\n")
    with pytest.raises(AssertionError):  # an output stored from an expression would escape the sum
        finite_outputs(HEAD + "\n" + body("res[0][0]=(a1+a2);", "return 0;") + "}\n")


def test_every_pass_still_finds_what_it_rewrites_in_casadis_printed_form():
    """The passes read CasADi's printed C: if a CasADi release prints it otherwise, the pass that no longer
    recognises it fails here by name (a pass that silently stops matching would leave slower, or unchecked, C)."""
    from derive import codegen, controllers

    assert [p.name for p in codegen.PASSES][:3] == ["portable_c", "fused_sincos", "fused_multiply_add"]
    # the (18) whole step alone: sin/cos, products, sig^a, guarded pointers, outputs
    step = controllers.step_kernel(controllers.command_kernel("payload", 18, "tanh"), controllers.attitude_kernel(),
                                   "payload", 18, "tanh")
    code, _ = codegen.casadi_c([step], step.name(), step.name())
    for p in codegen.PASSES:
        out = p.rewrite(code)
        assert out != code, f"pass {p.name} ({p.rewrites}) found nothing to rewrite in CasADi's printed C"
        code = out
    assert code == codegen.apply_passes(codegen.casadi_c([step], step.name(), step.name())[0], kernel=True)


def test_casadis_pre_c99_fallback_is_dropped():
    from derive.codegen import portable_c

    src = ("static casadi_real casadi_expm1(casadi_real x) {\n/* Pre-c99 compatibility */\n"
           "#if __STDC_VERSION__ < 199901L\n  return exp(x)-1;\n#else\n  return expm1(x);\n#endif\n}\n")
    assert portable_c(src) == "static casadi_real casadi_expm1(casadi_real x) {\n  return usps_expm1(x);\n}\n"


def test_the_one_call_step_is_the_two_loops_statements_each_value_once():
    from derive.codegen import composed_step

    def kernel(*lines):
        return HEAD + "\n" + body("(void)arg; (void)res; (void)iw; (void)w; (void)mem;", *lines, "return 0;") + "}\n"

    command = kernel("casadi_real a0, a1, a2;", "a0=arg[0]? arg[0][3] : 0;", "a1=arg[5]? arg[5][0] : 0;",
                     "a2=(a0*a1);", "if (res[2]!=0) res[2][0]=a2;")
    # the attitude loop reads Θ (the step's x[3]) again, and the command through its argument 2
    attitude = kernel("casadi_real a0, a1, a2, a3;", "a0=arg[0]? arg[0][0] : 0;", "a1=arg[2]? arg[2][0] : 0;",
                      "a2=arg[6]? arg[6][0] : 0;", "a3=(a0*a2);", "a3=(a3-a1);", "if (res[0]!=0) res[0][0]=a3;")
    wiring = {"command_args": {0: 0, 5: 6}, "attitude_args": {(0, 0): "arg[0][3]", (2, 0): "res", (6, 0): "arg[6][0]"},
              "attitude_res": {0: 6}}
    with pytest.raises(AssertionError, match="variable reuse"):  # needs one variable per value
        composed_step(kernel("casadi_real a9;", "return 0;"), command, attitude, **wiring)
    attitude = attitude.replace("a3=(a3-a1);", "a4=(a3-a1);").replace("res[0][0]=a3", "res[0][0]=a4")
    attitude = attitude.replace("a2, a3;", "a2, a3, a4;")
    out = composed_step(kernel("casadi_real a9;"), command, attitude, **wiring)
    # x[3] and k[0] are read once; the attitude loop's product of them is the position loop's a2
    assert out == kernel("casadi_real a0, a1, a2;", "casadi_real a007;", "a0=arg[0]? arg[0][3] : 0;",
                         "a1=arg[6]? arg[6][0] : 0;", "a2=(a0*a1);", "if (res[2]!=0) res[2][0]=a2;", "a007=(a2-a2);",
                         "if (res[6]!=0) res[6][0]=a007;")
